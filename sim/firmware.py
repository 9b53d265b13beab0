"""The generated F28379D firmware, built for the host against the fake driverlib
(firmware/host/driverlib), driven period by period in the closed loop (issue 13).

``pecgen simulate ... --impl firmware`` runs :class:`FirmwareMPC`: the ADC model's codes go
into the fake's conversion results, the fake's SOC at TBCTR = 0 raises the ADC interrupt, the
real ``<spec>_control_isr()`` reads them, steps the MPC and writes CMPA and AQCTLA; the
plant runs the period with what the ePWM has loaded from its shadow registers, and the
CMPSS comparators see the period's peak pin voltages. CPU2's task runs after each ISR
(the host has one thread, so the hand-over's timing is the earliest the hardware allows).
"""
from __future__ import annotations

import ctypes
import math
import tempfile
from pathlib import Path

from codegen.core import contract
from codegen.emit import printer as emit
from codegen.emit.gcc import compile_c
from codegen.errors import PecgenError
from codegen.estimators.health import instants, observable
from codegen.pipeline import Compiled, identifier_hands_over, identifier_runs
from codegen.sampling import codes_error
from codegen.targets.backends import firmware_of
from codegen.timing.audit import cycles_per_period, sensed_adc_latency

from .controllers import Decision, GeneratedMPC

ROOT = Path(__file__).resolve().parent.parent
FAKE_DIR = ROOT / "firmware" / "host" / "driverlib"
MODULES = "ABCD"


def generator(spec):
    """The firmware generator of the spec's target (codegen.targets.backends); the host
    build needs one."""
    fw = firmware_of(spec)
    if fw is None:
        raise PecgenError(f"target {spec.target.name} has no firmware generator: run the step alone (--impl c)")
    return fw


def build_firmware(comp: Compiled, workdir: Path) -> ctypes.CDLL:
    """Write the step, the PINN and the firmware tree into ``workdir``; compile the host
    sources with the project's strict flags and the fake driverlib; load the library."""
    fw = generator(comp.spec)
    files = dict(comp.files)
    files.update(fw.render_firmware(comp))
    for name, text in files.items():
        (workdir / name).parent.mkdir(parents=True, exist_ok=True)
        (workdir / name).write_text(text)
    p = comp.spec.c_prefix
    sources = [workdir / f"{p}.c", *(workdir / fw.FIRMWARE_DIR / s for s in fw.HOST_SOURCES), FAKE_DIR / "fake_driverlib.c"]
    for extra in (f"{p}_pinn.c", f"{p}_health.c", f"{p}_ident_features.c", f"{p}_identifier.c"):
        if (workdir / extra).exists():
            sources.append(workdir / extra)
    lib = compile_c(sources, workdir / f"lib{p}_firmware.so",
                    ["-I", str(workdir), "-I", str(workdir / fw.FIRMWARE_DIR), "-I", str(FAKE_DIR)])
    return ctypes.CDLL(str(lib.resolve()))


class FirmwareMPC:
    """The generated firmware in the loop: ADC codes in, the ePWM's gate out."""

    name = "mpc-firmware"
    drives_gate = True                # the loop takes the applied (u, on-ticks) from :meth:`gate`

    def __init__(self, comp: Compiled, workdir: Path | None = None, isr_cycles: float | None = None):
        """``isr_cycles``: run the ISR as long as that many CPU cycles (e.g. the audit's figure):
        its CMPA and AQCTLA writes land when it would end, and the samples that come in while it
        runs raise no interrupt of their own. None: the ISR takes no time."""
        self.fw = generator(comp.spec)
        self.fw.check(comp.spec)
        self._tmp = None
        if workdir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="pecgen-fw-")
            workdir = Path(self._tmp.name)
        self.comp, self.spec = comp, comp.spec
        self.lib = build_firmware(comp, workdir)
        p = comp.spec.c_prefix
        L = self.lib
        L.fake_reset.argtypes = [ctypes.c_double]
        L.fake_set_input_code.argtypes = [ctypes.c_uint16] * 3
        L.fake_set_pin_peak.argtypes = [ctypes.c_uint16, ctypes.c_uint16, ctypes.c_double]
        L.fake_period_start.restype = ctypes.c_int16
        L.fake_dispatch.restype = ctypes.c_int16
        L.fake_gate.argtypes = [ctypes.POINTER(ctypes.c_uint16), ctypes.POINTER(ctypes.c_uint16),
                                ctypes.POINTER(ctypes.c_int16)]
        L.fake_tz_flags.restype = ctypes.c_uint16
        L.fake_pwm_periods.restype = ctypes.c_uint16
        L.fake_log.restype = ctypes.c_char_p
        self._boot = getattr(L, f"{p}_cpu1_boot")
        self._boot.restype = ctypes.c_int16
        self._cpu2_boot = getattr(L, f"{p}_cpu2_boot")
        self._cpu2_poll = getattr(L, f"{p}_cpu2_poll")
        self._cpu2_poll.restype = ctypes.c_int16
        self._background = getattr(L, f"{p}_cpu1_background")
        self._selftest = ctypes.c_int16.in_dll(L, f"{p}_selftest_failures")
        self.sensors = comp.spec.plant.sensors
        # (module, ADCIN) of each conversion, in the ADC model's order of codes (sim.loop.ADC)
        self.channels = ([(MODULES.index(s.module), s.input) for s in self.sensors.channels]
                         + [(MODULES.index(p[0]), int(p[1:])) for s in self.sensors.channels for p in s.extra_pins])
        self.duties = comp.spec.controller.duty_set
        self._cmpa, self._aq, self._trip = ctypes.c_uint16(), ctypes.c_uint16(), ctypes.c_int16()
        cpu1 = type("C1", (ctypes.Structure,), {"_fields_": self._cpu1_fields()})
        self.cpu1 = cpu1.in_dll(L, f"{p}_cpu1")
        self.trips: list[int] = []            # periods since reset (warm-up included) at which a hardware trip began
        self.isr_cycles = isr_cycles
        self.health = comp.health is not None      # the capacitor health monitor, on CPU2
        self.ident = identifier_runs(comp)      # the windowed identifier, on CPU2, from the monitor's ring
        if self.health:
            # the loop samples each period at the monitor's four instants and hands their codes to
            # observe(), which puts them in the fake's SOC1-3 results for the next ISR to read
            self.observes_instants = self.observes_off_first = self.observes_codes = True
            L.fake_soc_tick.restype = ctypes.c_uint16
            L.fake_soc_tick.argtypes = [ctypes.c_uint16, ctypes.c_uint16]
            L.fake_set_soc_result.argtypes = [ctypes.c_uint16] * 3
            self._health_modules = [MODULES.index(comp.spec.plant.sensors[ch].module) for ch in ("i_L", "v_C")]
            self._from_cpu2 = self._from_cpu2_struct().in_dll(L, f"{p}_from_cpu2")
            self._ticks = comp.health.ticks                  # the PWM period in EPWMCLK ticks
            self.instant_mismatches = 0
        if isr_cycles is not None:
            model = comp.spec.target.device.cost_model
            self._period_cycles = cycles_per_period(model, comp.spec)
            self._latency = sensed_adc_latency(model, comp.spec)
            L.fake_shadow.argtypes = [ctypes.POINTER(ctypes.c_uint16), ctypes.POINTER(ctypes.c_uint16)]
            L.fake_set_shadow.argtypes = [ctypes.c_uint16, ctypes.c_uint16]
            self.name = "mpc-firmware-timed"

    def _cpu1_fields(self):
        """The head of <spec>_cpu1_t after the step state: what the tests read back."""
        from .controllers import _struct
        state = _struct(emit.interface(self.comp.c_graph)[1])
        return [("mpc", state), ("started", ctypes.c_int16), ("applied_u", ctypes.c_int16),
                ("applied_d", ctypes.c_int32), ("protect", ctypes.c_int16), ("gate", ctypes.c_uint16)]

    def _from_cpu2_struct(self):
        """<spec>_from_cpu2_t (shared.h), as far as the health monitor's fields at its end."""
        from codegen.estimators.health import COut

        from .controllers import _struct
        params = emit.param_fields(self.comp.c_graph)
        fields = [("params", _struct(params) * 2)] if params else []
        fields += [("active", ctypes.c_uint16), ("updates", ctypes.c_uint32), ("update_count", ctypes.c_uint32),
                   ("health_tail", ctypes.c_uint16), ("health_windows", ctypes.c_uint32), ("health", COut)]
        if self.ident:
            fields += [("ident_windows", ctypes.c_uint32), ("ident", ctypes.c_int32 * len(contract.IDENTIFIER_OUTPUTS))]
            if self.comp.identifier.take is not None:
                fields += [("ident_taken", ctypes.c_uint32), ("pinn", ctypes.c_int32 * contract.PINN_N_OUT)]
        return type("FromCpu2", (ctypes.Structure,), {"_fields_": fields})

    def observe(self, samples, d: float, v_in: float, u: int = 1) -> None:
        """The period's instants (ADC codes of i_L and v_C; None: not sampled) into the results
        of the SOCs that the firmware's compare values fired (SOC1-3 or SOC4-6, alternate
        periods); each SOC's tick must be the plant's instant (first // 2, first, first +
        second // 2: codegen.estimators.health.instants), else ``instant_mismatches`` counts it."""
        if samples is None:
            return
        N = self._ticks
        want = instants(N, u, round(d * N))
        for n in range(1, 7):                 # SOC1-3 and SOC4-6: the firmware alternates the two sets
            k = (n - 1) % 3 + 1               # the instant: the first interval's middle, the switch, the second's
            for m, code in zip(self._health_modules, samples[k]):
                tick = int(self.lib.fake_soc_tick(m, n))
                if tick == 0xFFFF:
                    continue
                if tick != want[k - 1]:
                    self.instant_mismatches += 1
                self.lib.fake_set_soc_result(m, n, int(code))

    def health_state(self) -> dict:
        """What CPU2's monitor has published: its windows and the last one's outputs."""
        f = self._from_cpu2
        return {"windows": int(f.health_windows), **{k: getattr(f.health, k) for k, _ in f.health._fields_}}

    def ident_state(self) -> dict:
        """What CPU2's identifier has published: its windows, and the last one's estimate of
        each parameter (SI: the converter section's value times e^(ln theta/theta_0)) and its
        sigma (relative), from the network's IQ outputs."""
        from codegen.estimators.identifier import output_q
        f = self._from_cpu2
        out = dict(zip(contract.IDENTIFIER_OUTPUTS, [int(v) * 2.0 ** -int(q) for v, q in
                                                     zip(f.ident, output_q(self.comp.identifier))]))
        nominal = dict(zip(contract.PINN_PARAMS, contract.nominal_theta(self.spec)))
        return {"windows": int(f.ident_windows), **{p: nominal[p] * math.exp(out[f"ln_{p}"]) for p in contract.PINN_PARAMS},
                **{f"sigma_{p}": math.exp(out[f"ln_sigma_{p}"]) for p in contract.PINN_PARAMS}}

    def cpu2_summary(self) -> dict:
        """What CPU2 published over the run (``pecgen simulate --impl firmware``): the health
        monitor's windows; the identifier's windows, how many handed L to the step, the last
        one's L and sigma_L, and the L the step's T_s/L now stands for."""
        out: dict = {}
        if self.health:
            out["health_windows"] = len(self.health_windows)
        if self.ident:
            last = self.ident_windows[-1] if self.ident_windows else None
            f = self._from_cpu2
            out["identifier"] = {"windows": len(self.ident_windows), "handed_over": int(getattr(f, "ident_taken", 0)),
                                 "last_L_H": last["L"] if last else None, "last_sigma_L": last["sigma_L"] if last else None,
                                 "step_L_H": None}
            if self.comp.identifier.take is not None:      # the step's T_s/L, which the hand-over writes
                q = next(x.q for x in emit.param_fields(self.comp.c_graph) if x.name == "TsL")
                out["identifier"]["step_L_H"] = self.spec.T_s / (f.params[f.active].TsL * 2.0 ** -q)
        return out

    def reset(self, v_o: float) -> None:
        self.lib.fake_reset(self.sensors.comparator_reference)
        self._cpu2_boot()                      # CPU2 first: CPU1's boot waits for its ready flag
        self.boot_status = int(self._boot())
        set_up = int(self.lib.fake_pwm_periods())
        if set_up != self.spec.pwm_periods:        # the gate's loads would not land where sim/ runs them
            raise PecgenError(f"internal: the firmware's ePWMs run {set_up} switching periods per control period "
                              f"(0: a set-up the bench cannot run), the spec's sampling.pwm_periods {self.spec.pwm_periods}")
        self.k = 0
        self.trips = []
        self._was_tripped = True           # held off by the boot's forced trip until the PWM starts
        self._free_at = 0                  # (isr_cycles) the first period whose sample can start an ISR
        self._pending = None               # (isr_cycles) (period, CMPA, AQCTLA): an ISR's writes, when they land
        self.tripped = False
        self.protect = 0
        self.health_windows: list[dict] = []          # CPU2's monitor: each window's outputs, as it closed
        self.ident_windows: list[dict] = []           # CPU2's identifier: each window's estimate, as it closed

    @property
    def selftest_failures(self) -> int:
        return int(self._selftest.value)

    def step_codes(self, codes) -> Decision | None:
        """One period: TBCTR = 0 (shadow load, SOC), the ISR, CPU2 and CPU1's idle work.
        Returns the ISR's decision (None when no interrupt fired)."""
        if len(codes) != len(self.channels):
            raise codes_error(self.sensors, len(codes))
        for (m, ch), c in zip(self.channels, codes):
            self.lib.fake_set_input_code(m, ch, int(c))
        k = self.k
        self.k += 1
        if self.isr_cycles is None:
            fired = self.lib.fake_period_start() and self.lib.fake_dispatch()
        else:
            fired = self._timed_period(k)
        if not fired:
            return None
        self._cpu2_poll()
        self._background()
        if self.health and int(self._from_cpu2.health_windows) > len(self.health_windows):
            self.health_windows.append(dict(self.health_state(), period=self.k))
        if self.ident and int(self._from_cpu2.ident_windows) > len(self.ident_windows):
            self.ident_windows.append(dict(self.ident_state(), period=self.k))
        self.protect = int(self.cpu1.protect)
        k, M = int(self.cpu1.gate), len(self.duties)
        if k >= 2 * M:                         # held off: a trip, or (a rate split) the first period
            return Decision(0, 0.0, None)
        u, j = divmod(k, M)
        return Decision(u, self.duties[j], j)

    def _timed_period(self, k: int) -> bool:
        """One period with the ISR taking ``isr_cycles``: a pending write lands in the shadow
        registers before this period's zero if the ISR ended in the last period; an ISR starts
        only on a sample that comes after the last one ended (the others are lost, as an ADC
        interrupt flag that is already set is lost)."""
        if self._pending is not None and self._pending[0] == k:
            self.lib.fake_set_shadow(self._pending[1], self._pending[2])
            self._pending = None
        if not self.lib.fake_period_start() or k < self._free_at:
            return False
        old_c, old_a, new_c, new_a = (ctypes.c_uint16() for _ in range(4))
        self.lib.fake_shadow(ctypes.byref(old_c), ctypes.byref(old_a))
        if not self.lib.fake_dispatch():
            return False
        self.lib.fake_shadow(ctypes.byref(new_c), ctypes.byref(new_a))
        self.lib.fake_set_shadow(old_c.value, old_a.value)         # not yet written: the ISR is still running
        end = self._latency + self.isr_cycles                      # cycles after this period's zero
        self._pending = (k + int(end // self._period_cycles) + 1, new_c.value, new_a.value)
        self._free_at = k + int(self.isr_cycles // self._period_cycles) + 1
        return True

    def gate(self) -> tuple[int, int]:
        """(u, on-ticks) the ePWM drives this period: its loaded CMPA and AQCTLA, or off when
        a trip holds it."""
        self.lib.fake_gate(ctypes.byref(self._cmpa), ctypes.byref(self._aq), ctypes.byref(self._trip))
        tripped = bool(self._trip.value)
        if tripped and self.boot_status == 0 and not self._was_tripped:
            self.trips.append(self.k - 1)
        self._was_tripped = tripped
        self.tripped = tripped
        if tripped:
            return 0, 0
        return self.fw.decode_gate(self.spec, self._cmpa.value, self._aq.value)

    def after_period(self, i_L_peak: float, v_o_peak: float) -> None:
        """The period's peaks on the analog pins, for the CMPSS comparators."""
        for s, x in zip(self.sensors.channels, (i_L_peak, v_o_peak, None)):
            if x is not None:
                self.lib.fake_set_pin_peak(MODULES.index(s.module), s.input, s.gain * x + s.offset)

    def config_log(self) -> list[tuple[str, tuple[int, ...]]]:
        out = []
        for line in self.lib.fake_log().decode().splitlines():
            name, *args = line.split()
            out.append((name, tuple(int(a) for a in args)))
        return out

    def diagnostics(self) -> dict:
        return {}


class IdentifierTwin(GeneratedMPC):
    """The SIL step of firmware whose CPU2 hands the identifier's L to the step: the step with
    the spec's nominal coefficients (the PINN runs on CPU2, but its estimate is not applied:
    docs/pinn.md), and the identifier's generated C (its features, network and
    ``<spec>_ident_take``: codegen.estimators.identifier.HostIdentifier) on the periods the ISR
    hands CPU2 (on first, one in ``pinn.identifier.every``, where the ADC can convert the
    instants: codegen.estimators.health.observable), from the same codes, scaled as CPU2 scales
    them. A period's reads reach CPU2 after the next ISR, so a T_s/L taken from period k is the
    step's from period k + 2, and is held until the next one. It cooperates with another
    observer of the same samples (pinn.health.firmware_twin puts the health monitor beside it):
    its own state is named ``_ident_*``, and ``observe`` passes the samples on."""
    observes_instants = observes_off_first = observes_codes = True

    def __init__(self, comp: Compiled, **kw):
        from codegen.estimators.identifier import HostIdentifier
        if kw.pop("adaptive", False):
            raise ValueError("IdentifierTwin: the firmware that hands over L does not apply the PINN's estimate")
        super().__init__(comp, adaptive=False, **kw)
        self.host = HostIdentifier(comp)
        self._ident_instants = comp.health          # the ADC's instants (codegen.estimators.health.observable)
        self._ident_every = comp.spec.pinn.identifier.every

    def reset(self, v_o: float) -> None:
        super().reset(v_o)
        self.host.features.reset()
        self._ident_period = 0
        self._ident_start = (0, 0, 0)
        self._pending: int | None = None   # taken from the period just observed: in after the next step
        self.taken: list[int] = []         # the period of each window whose L was taken

    def _step_iq(self, i_L: int, v_C: int, v_in: int):
        # this period's SOC0 sample (each channel's first pin): the identifier's start and V_in
        self._ident_start = (i_L, v_C, v_in) if self.first_iq is None else self.first_iq
        dec = super()._step_iq(i_L, v_C, v_in)
        if self._pending is not None:      # CPU2 after this ISR: the last period's window closed
            self.P.TsL, self._pending = self._pending, None
        return dec

    def observe(self, samples, d: float, v_in: float, u: int = 1) -> None:
        super().observe(samples, d, v_in, u)
        self._ident_period += 1
        if self._ident_period % self._ident_every or samples is None or u == 0:
            return
        n_on = round(d * self._ident_instants.ticks)
        if not observable(self._ident_instants, 1, n_on):
            return
        i0, v0, vin0 = self._ident_start
        i = [i0] + [self.scales[0].iq(a) for a, _ in samples[1:]]
        v = [v0] + [self.scales[1].iq(b) for _, b in samples[1:]]
        out = self.host.observe(i, v, vin0, n_on, self._ident_period // self._ident_every)
        if out is not None:
            took, TsL = self.host.take(out, int(self.P.TsL))
            if took:
                self._pending = TsL
                self.taken.append(self._ident_period)


def sil_twin(f: FirmwareMPC):
    """The SIL step (`--impl c`) that the firmware ``f`` must equal: with the health monitor the
    plant is sampled at its instants, which splits each period there (a saturating inductor's L
    is then held over other chunks), so the twin's plant is split the same way; where CPU2 hands
    the identifier's L to the step, :class:`IdentifierTwin`."""
    if identifier_hands_over(f.comp):
        return IdentifierTwin(f.comp)
    g = GeneratedMPC(f.comp)
    g.observes_instants = g.observes_off_first = f.health
    return g


def compare_with_sil(comp: Compiled, scenarios=None) -> list[dict]:
    """Every scenario with the firmware in the loop and with the SIL step (`--impl c`), the
    same ADC codes in: the decisions must be identical in every period up to the first
    hardware (CMPSS) trip, which the SIL does not model. One row per scenario."""
    import numpy as np

    from .loop import run
    spec = comp.spec
    f = FirmwareMPC(comp)
    g = sil_twin(f)
    rows = []
    for sc in (spec.scenarios if scenarios is None else scenarios):
        rf, rc = run(spec, sc, f), run(spec, sc, g)
        tripped = np.nonzero(rf.hw_trip)[0]
        upto = int(tripped[0]) if tripped.size else len(rf.decision)
        rows.append({"scenario": sc.name, "periods": int(len(rf.decision)),
                     "mismatches": int(np.count_nonzero(rf.decision[:upto] != rc.decision[:upto])),
                     "compared_periods": upto, "hw_trip_s": float(rf.t[upto]) if tripped.size else None,
                     "hw_trips": len(f.trips), "v_o_peak_v": float(np.max(rf.v_o_max)),
                     "v_o_peak_sil_v": float(np.max(rc.v_o_max)), "isr_missing": int(np.count_nonzero(rf.decision == -2)),
                     "selftest_failures": f.selftest_failures, "boot": f.boot_status})
    return rows
