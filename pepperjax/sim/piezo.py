"""Digital twin of the piezo touch sensor, prototype II (thesis §4.4.5), at the ADC.

What it reproduces (constants of the thesis unless marked *twin*):

* the reading stack sampled by a 12-bit ADC at ~994 kSPS in 512-sample packets, 1241 bins per
  volt; one packet per 13 ms reading (or per 100 ms in the stability test);
* the amplitude at resonance from the stack chain eq. 4-7 -> 4-8 -> 4-9 (0.2 V drive) times the
  multi-mode response of :mod:`pepperjax.touch.resonance` (*twin*: a 3.6 mV/nm charge sensitivity
  so a packet at the 71 kHz peak has energy ~3.1e4, as Fig. 4-24: std 401 = 1.3 % of the mean);
* the sharp 49.4 kHz mode (Q 500) made unstable by the DDS generator's frequency wander
  (*twin*: 18 Hz rms per packet), and the broad, stable 71 kHz mode (Q 45);
* ADC noise (1 bin rms) + 12-bit quantization, drive-amplitude jitter, a weak low-frequency
  component (Fig. 4-25), a run-to-run gain spread (why the sensor must be calibrated at switch-on),
  slow bounded drift (up to ~2 % in 10 min, §4.4.5), movement noise (std 1.5-2.2 % of the mean
  energy while the manipulator moves);
* stem touches: added mass and stiffness at the contact point proportional to the contact force
  (0.06-0.3 N, mostly on the wings) and a touch quality, giving drops of ~11-73 % at 71 kHz;
  leaf touches: a few mN on a compliant leaf, no measurable change.

Randomness is explicit: every function takes ``key=`` (keyword only). Timelines are host-side
NumPy (the experiment's script); the signal maths is JAX.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, PRNGKeyArray

from .._errors import InputError
from ..touch.log import ADC_SAMPLE_RATE_HZ, FREE, LEAF, STEM, Packets, PacketTruth
from ..touch.resonance import (
    Modes,
    coupling_force,
    frequency_response,
    prototype2_modes,
    reading_elongation,
    shifted_modes,
    stack_elongation,
)

__all__ = [
    "FREE",
    "LEAF",
    "STEM",
    "PiezoSpec",
    "RunState",
    "Timeline",
    "concat",
    "contact_load",
    "detection_session",
    "free_timeline",
    "packet_amplitudes",
    "peak_amplitude_bins",
    "simulate_energies",
    "simulate_packets",
    "stability_session",
    "sweep_timeline",
    "touch_trials",
]

_KINDS = {"stem": STEM, "leaf": LEAF}


class PiezoSpec(eqx.Module):
    """Parameters of the twin (defaults: prototype II as in the thesis; see the module notes)."""

    modes: Modes = eqx.field(default_factory=prototype2_modes)
    sample_rate_hz: float = ADC_SAMPLE_RATE_HZ
    samples_per_packet: int = eqx.field(default=512, static=True)
    adc_bits: int = eqx.field(default=12, static=True)
    bins_per_volt: float = 1241.0
    bias_bins: float = 2048.0
    # stack chain, eq. 4-7..4-9 (twin values for a 3x3x5 mm stack, 0.2 V drive)
    drive_voltage_v: float = 0.2
    n_layers: float = 45.0
    d33_m_per_v: float = 5.5e-10
    k_stack_n_per_m: float = 6.0e7
    k_tip_n_per_m: float = 6.0e7
    volts_per_metre: float = 3.6e6
    # noise
    noise_bins: float = 1.0
    amplitude_jitter: float = 0.003
    freq_jitter_hz: float = 18.0
    lowfreq_hz: float = 1500.0
    lowfreq_bins: float = 0.4
    run_gain_spread: float = 0.08
    drift_max: float = 0.009
    drift_period_s: tuple[float, float] = (1800.0, 3600.0)
    movement_noise: tuple[float, float] = (0.004, 0.009)
    packet_period_s: float = 0.013
    # contacts: added mass / stiffness per newton of contact force, times a touch quality
    stem_mass_per_n: float = 7.2e-5
    stem_stiffness_per_n: float = 2.4e6
    stem_quality_sigma: float = 0.25
    stem_force_n: tuple[float, float] = (0.1, 0.3)
    leaf_mass_per_n: float = 1.0e-5
    leaf_stiffness_per_n: float = 1.0e5
    leaf_force_n: tuple[float, float] = (0.0, 0.02)

    @property
    def volts_per_bin(self) -> float:
        return 1.0 / self.bins_per_volt


def peak_amplitude_bins(spec: PiezoSpec) -> Float[Array, ""]:
    """Reading-stack amplitude (bins) for ``|H| = 1``, from the stack chain eq. 4-7 -> 4-8 -> 4-9.

    ``dL0 = n V d33`` (eq. 4-7), ``F = k_T1 dL0 (1 - k_T1 / (k_T1 + k_S))`` (eq. 4-8),
    ``dL = F / k_T2`` (eq. 4-9, no counter force); volts = ``dL * volts_per_metre``.
    """
    dl0 = stack_elongation(spec.n_layers, spec.drive_voltage_v, spec.d33_m_per_v)
    f = coupling_force(spec.k_stack_n_per_m, dl0, spec.k_tip_n_per_m)
    dl = reading_elongation(f, 0.0, spec.k_stack_n_per_m)
    return dl * spec.volts_per_metre * spec.bins_per_volt


class Timeline(NamedTuple):
    """What happens at each packet (host NumPy arrays of shape (P,)).

    ``t_s`` time; ``drive_hz`` drive frequency; ``moving`` manipulator moving; ``kind`` FREE /
    STEM / LEAF; ``force_n`` contact force; ``position`` contact point ``u`` in [-1, 1];
    ``added_mass_kg``, ``added_stiffness`` (N/m) of the contact; ``recalibrate`` the detector is
    asked to recalibrate (a move ended); ``trial`` index of the touch trial (-1 outside).
    """

    t_s: np.ndarray
    drive_hz: np.ndarray
    moving: np.ndarray
    kind: np.ndarray
    force_n: np.ndarray
    position: np.ndarray
    added_mass_kg: np.ndarray
    added_stiffness: np.ndarray
    recalibrate: np.ndarray
    trial: np.ndarray

    @property
    def n_packets(self) -> int:
        return int(self.t_s.shape[0])

    def truth(self) -> PacketTruth:
        return PacketTruth(
            self.kind.astype(np.int32),
            self.force_n,
            self.position,
            self.added_mass_kg,
            self.added_stiffness,
            self.moving,
            self.recalibrate,
            self.trial.astype(np.int32),
        )


def free_timeline(
    n_packets: int,
    *,
    drive_hz: float = 71e3,
    moving: bool = False,
    period_s: float = 0.013,
    t0_s: float = 0.0,
) -> Timeline:
    """``n_packets`` packets without contact (static or with the manipulator moving)."""
    n = int(n_packets)
    if n < 1:
        raise InputError("n_packets", n_packets, "need at least one packet")
    z = np.zeros(n)
    return Timeline(
        t0_s + period_s * np.arange(n),
        np.full(n, float(drive_hz)),
        np.full(n, bool(moving)),
        np.zeros(n, np.int32),
        z,
        z.copy(),
        z.copy(),
        z.copy(),
        np.zeros(n, bool),
        np.full(n, -1, np.int32),
    )


def sweep_timeline(
    freqs_hz: ArrayLike, *, n_repeats: int = 1, period_s: float = 0.013, t0_s: float = 0.0
) -> Timeline:
    """A frequency-response test: one packet per frequency, the sweep repeated ``n_repeats`` x."""
    f = np.tile(np.asarray(freqs_hz, dtype=float), int(n_repeats))
    tl = free_timeline(f.size, period_s=period_s, t0_s=t0_s)
    return tl._replace(drive_hz=f)


def concat(*timelines: Timeline) -> Timeline:
    """Join timelines; each one's clock continues from the end of the previous one."""
    out, t0, trial0 = [], 0.0, 0
    for tl in timelines:
        dt = float(np.median(np.diff(tl.t_s))) if tl.n_packets > 1 else 0.013
        tr = np.where(tl.trial >= 0, tl.trial + trial0, -1)
        out.append(tl._replace(t_s=tl.t_s - tl.t_s[0] + t0, trial=tr))
        t0 = float(out[-1].t_s[-1]) + dt
        trial0 = int(max(trial0, tr.max() + 1))
    return Timeline(*(np.concatenate(cols) for cols in zip(*out, strict=True)))


def contact_load(
    kind: ArrayLike, force_n: ArrayLike, quality: ArrayLike, spec: PiezoSpec
) -> tuple[np.ndarray, np.ndarray]:
    """Added mass (kg) and stiffness (N/m) of contacts of ``kind`` (STEM/LEAF) at ``force_n``."""
    kind = np.asarray(kind)
    f = np.asarray(force_n, dtype=float) * np.asarray(quality, dtype=float)
    stem = kind == STEM
    leaf = kind == LEAF
    m = np.where(stem, spec.stem_mass_per_n * f, np.where(leaf, spec.leaf_mass_per_n * f, 0.0))
    k = np.where(
        stem, spec.stem_stiffness_per_n * f, np.where(leaf, spec.leaf_stiffness_per_n * f, 0.0)
    )
    return m, k


def touch_trials(
    n_trials: int,
    kind: str = "stem",
    *,
    key: PRNGKeyArray,
    spec: PiezoSpec | None = None,
    drive_hz: float = 71e3,
    calib_packets: int = 20,
    approach_packets: int = 60,
    contact_packets: int = 60,
    after_packets: int = 40,
    period_s: float = 0.013,
) -> Timeline:
    """Field-test-like touch trials (§4.4.5): recalibrate, approach, touch, withdraw.

    Each trial: the manipulator stops and the detector recalibrates (static, ``calib_packets``),
    it approaches moving (``approach_packets``), touches a stem or a leaf (``contact_packets``,
    still moving slightly) and withdraws (``after_packets``). Stems: force uniform in
    ``spec.stem_force_n``, contact on a wing (``|u|`` in [0.6, 1]) with a log-normal touch
    quality; leaves: a few mN anywhere on the tip.
    """
    spec = PiezoSpec() if spec is None else spec
    if kind not in _KINDS:
        raise InputError("kind", kind, "one of 'stem', 'leaf'")
    n = int(n_trials)
    if n < 1:
        raise InputError("n_trials", n_trials, "need at least one trial")
    k_f, k_u, k_s, k_q = jax.random.split(key, 4)
    if kind == "stem":
        lo, hi = spec.stem_force_n
        u = np.asarray(jax.random.uniform(k_u, (n,), minval=0.6, maxval=1.0))
        u = u * np.where(np.asarray(jax.random.bernoulli(k_s, 0.5, (n,))), 1.0, -1.0)
        q = np.exp(spec.stem_quality_sigma * np.asarray(jax.random.normal(k_q, (n,))))
    else:
        lo, hi = spec.leaf_force_n
        u = np.asarray(jax.random.uniform(k_u, (n,), minval=-1.0, maxval=1.0))
        q = np.ones(n)
    force = np.asarray(jax.random.uniform(k_f, (n,), minval=lo, maxval=hi))
    mass, stiff = contact_load(np.full(n, _KINDS[kind]), force, q, spec)
    per = calib_packets + approach_packets + contact_packets + after_packets
    total = n * per
    tl = free_timeline(total, drive_hz=drive_hz, period_s=period_s)
    j = np.arange(total) % per
    trial = np.arange(total) // per
    touching = (j >= calib_packets + approach_packets) & (
        j < calib_packets + approach_packets + contact_packets
    )
    return tl._replace(
        moving=j >= calib_packets,
        kind=np.where(touching, _KINDS[kind], FREE).astype(np.int32),
        force_n=np.where(touching, force[trial], 0.0),
        position=np.where(touching, u[trial], 0.0),
        added_mass_kg=np.where(touching, mass[trial], 0.0),
        added_stiffness=np.where(touching, stiff[trial], 0.0),
        recalibrate=j == 0,
        trial=trial.astype(np.int32),
    )


class RunState(eqx.Module):
    """Per-run random state of the sensor (switch-on gain, drift, movement noise level)."""

    gain: Float[Array, ""]
    drift_amp: Float[Array, ""]
    drift_period_s: Float[Array, ""]
    drift_phase: Float[Array, ""]
    movement_std: Float[Array, ""]

    @staticmethod
    def sample(spec: PiezoSpec, *, key: PRNGKeyArray) -> RunState:
        k = jax.random.split(key, 5)
        u = [jax.random.uniform(ki) for ki in k]
        lo, hi = spec.drift_period_s
        mlo, mhi = spec.movement_noise
        return RunState(
            1.0 + spec.run_gain_spread * (2 * u[0] - 1),
            spec.drift_max * u[1],
            lo + (hi - lo) * u[2],
            2 * jnp.pi * u[3],
            mlo + (mhi - mlo) * u[4],
        )


# Fixed chunk sizes: every jitted kernel compiles once per process, whatever the stream length
# (the last chunk is padded; the padding is computed and dropped).
_AMP_CHUNK = 4096
_SAMPLE_CHUNK = 1024


def _pad(a: np.ndarray, n: int) -> np.ndarray:
    return np.pad(a, (0, n - a.shape[0]), mode="edge")


def _timeline_chunks(tl: Timeline):
    cols = [
        np.asarray(a, dtype=np.float32)
        for a in (tl.t_s, tl.drive_hz, tl.moving, tl.added_mass_kg, tl.added_stiffness, tl.position)
    ]
    for s in range(0, tl.n_packets, _AMP_CHUNK):
        yield tuple(jnp.asarray(_pad(c[s : s + _AMP_CHUNK], _AMP_CHUNK)) for c in cols)


@jax.jit
def _amplitudes(spec, run, key, t, drive, moving, mass, stiff, pos):
    k_f, k_a, k_m = jax.random.split(key, 3)
    p = t.shape[0]
    f_act = drive + spec.freq_jitter_hz * jax.random.normal(k_f, (p,))

    def one(f, m, k, u):
        return jnp.abs(frequency_response(f, shifted_modes(spec.modes, m, k, u)))

    h = jax.vmap(one)(f_act, mass, stiff, pos)
    drift = 1.0 + run.drift_amp * jnp.sin(2 * jnp.pi * t / run.drift_period_s + run.drift_phase)
    jit_ = 1.0 + spec.amplitude_jitter * jax.random.normal(k_a, (p,))
    jit_ = jit_ + moving * run.movement_std * jax.random.normal(k_m, (p,))
    return peak_amplitude_bins(spec) * run.gain * h * drift * jit_, f_act


def packet_amplitudes(
    timeline: Timeline, spec: PiezoSpec, run: RunState, *, key: PRNGKeyArray
) -> tuple[Float[Array, " P"], Float[Array, " P"]]:
    """Per packet: sine amplitude (bins) of the reading stack, actual generator frequency (Hz)."""
    out = [
        _amplitudes(spec, run, jax.random.fold_in(key, i), *cols)
        for i, cols in enumerate(_timeline_chunks(timeline))
    ]
    p = timeline.n_packets
    return jnp.concatenate([o[0] for o in out])[:p], jnp.concatenate([o[1] for o in out])[:p]


@jax.jit
def _samples(spec, amp, f_act, key):
    p, n = amp.shape[0], spec.samples_per_packet
    k_p, k_l, k_n = jax.random.split(key, 3)
    t = jnp.arange(n, dtype=jnp.float32) / spec.sample_rate_hz
    ph = jax.random.uniform(k_p, (p, 1), maxval=2 * jnp.pi)
    phl = jax.random.uniform(k_l, (p, 1), maxval=2 * jnp.pi)
    # phase in cycles reduced mod 1 keeps float32 accurate at 150 kHz
    cyc = jnp.mod(f_act[:, None] * t, 1.0)
    x = (
        spec.bias_bins
        + amp[:, None] * jnp.sin(2 * jnp.pi * cyc + ph)
        + spec.lowfreq_bins * jnp.sin(2 * jnp.pi * spec.lowfreq_hz * t + phl)
        + spec.noise_bins * jax.random.normal(k_n, (p, n))
    )
    return jnp.clip(jnp.round(x), 0, 2**spec.adc_bits - 1).astype(jnp.uint16)


def simulate_packets(
    timeline: Timeline,
    spec: PiezoSpec | None = None,
    *,
    key: PRNGKeyArray,
    run: RunState | None = None,
) -> Packets:
    """Simulate the ADC packets of a timeline (one sensor run: one switch-on gain and drift).

    Parameters
    ----------
    timeline : Timeline
    spec : PiezoSpec, optional
    key : PRNG key (keyword only)
    run : RunState, optional; sampled from ``key`` if not given.

    Packets are generated 1024 at a time (bounded memory, one compilation).
    """
    spec = PiezoSpec() if spec is None else spec
    k_run, k_amp, k_s = jax.random.split(key, 3)
    run = RunState.sample(spec, key=k_run) if run is None else run
    amp, f_act = packet_amplitudes(timeline, spec, run, key=k_amp)
    out = []
    amp, f_act = np.asarray(amp), np.asarray(f_act)
    c = _SAMPLE_CHUNK
    for i, s in enumerate(range(0, timeline.n_packets, c)):
        a, f = amp[s : s + c], f_act[s : s + c]
        x = _samples(
            spec, jnp.asarray(_pad(a, c)), jnp.asarray(_pad(f, c)), jax.random.fold_in(k_s, i)
        )
        out.append(np.asarray(x)[: a.shape[0]])
    return Packets(
        np.concatenate(out),
        np.asarray(timeline.t_s, dtype=float),
        np.asarray(timeline.drive_hz, dtype=float),
        float(spec.sample_rate_hz),
        float(spec.volts_per_bin),
        timeline.truth(),
    )


def simulate_energies(
    timeline: Timeline,
    spec: PiezoSpec | None = None,
    *,
    key: PRNGKeyArray,
    run: RunState | None = None,
) -> Float[Array, " P"]:
    """Packet energies (eq. 4-10, unit spacing) drawn directly, without the samples.

    Same amplitudes as :func:`simulate_packets`; the energy of a sine of amplitude ``a`` plus
    white noise of variance ``s2`` (ADC noise, quantization 1/12, the low-frequency component)
    over ``N`` samples is drawn from its Gaussian approximation: mean ``(N - 1)(a**2 / 2 + s2)``,
    variance ``4 s2 (N - 1) a**2 / 2 + 2 N s2**2``. Fast enough for hours of packets.
    """
    spec = PiezoSpec() if spec is None else spec
    k_run, k_amp, k_e = jax.random.split(key, 3)
    run = RunState.sample(spec, key=k_run) if run is None else run
    amp, _ = packet_amplitudes(timeline, spec, run, key=k_amp)
    n = spec.samples_per_packet
    s2 = spec.noise_bins**2 + 1.0 / 12.0 + spec.lowfreq_bins**2 / 2.0
    sig = (n - 1) * amp**2 / 2.0
    z1, z2 = jax.random.normal(k_e, (2, amp.shape[0]))
    return sig + (n - 1) * s2 + jnp.sqrt(4.0 * s2 * sig) * z1 + jnp.sqrt(2.0 * n) * s2 * z2


def stability_session(
    candidates_hz: Sequence[float], *, n_runs: int, n_packets: int, period_s: float = 0.013
) -> Timeline:
    """The stability test of Fig. 4-24: ``n_runs`` runs of ``n_packets`` free packets at each
    candidate drive frequency, one after the other (run ``r`` of candidate ``c`` is the slice
    ``[(c * n_runs + r) * n_packets, ... + n_packets)``; ``trial`` numbers the runs)."""
    tls = []
    for c in candidates_hz:
        for r in range(int(n_runs)):
            tl = free_timeline(n_packets, drive_hz=float(c), period_s=period_s)
            tls.append(tl._replace(trial=np.full(int(n_packets), r, np.int32)))
    return concat(*tls)


def detection_session(
    *,
    key: PRNGKeyArray,
    spec: PiezoSpec,
    n_stems: int,
    n_leaves: int = 0,
    movement_minutes: float = 0.0,
    drive_hz: float = 71e3,
    period_s: float = 0.013,
) -> Timeline:
    """The detector's field test (§4.4.5): ``n_stems`` stem touches, ``n_leaves`` leaf touches
    and ``movement_minutes`` of the manipulator moving without contact (recalibrated once at its
    start), in that order."""
    k1, k2 = jax.random.split(key)
    parts = [touch_trials(n_stems, "stem", key=k1, spec=spec, drive_hz=drive_hz, period_s=period_s)]
    if n_leaves:
        parts.append(
            touch_trials(n_leaves, "leaf", key=k2, spec=spec, drive_hz=drive_hz, period_s=period_s)
        )
    n_move = round(movement_minutes * 60.0 / period_s)
    if n_move:
        mv = free_timeline(n_move, drive_hz=drive_hz, moving=True, period_s=period_s)
        parts.append(mv._replace(recalibrate=np.arange(n_move) == 0))
    return concat(*parts)
