# pipeline=prototype2 (the default): Prototype II's pipeline (thesis §3.3.2; pepperjax.pipeline),
# set by the vision, cloud, model and cpd groups.
name: prototype2
