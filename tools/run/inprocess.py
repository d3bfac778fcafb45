"""Plant and firmware in one process over python-can's ``virtual`` bus, interleaved tick by
tick in lockstep order. Same PlantProcess / TcuProcess code as the two-process bench; used by
tests (allocation, behaviour) and the firmware benchmark, where two processes would only add
scheduling noise. The two-process path is exercised by the end-to-end tests.
"""
from __future__ import annotations

import itertools
from pathlib import Path

from brdct_common.can_node import CanNode
from brdct_common.transport import open_bus
from firmware_py.cli import build_application
from firmware_py.process import FirmwareConfig, TcuProcess
from plant_sim.bench import Bench
from plant_sim.params import BenchParams, load_variant
from plant_sim.process import PlantConfig, PlantProcess
from plant_sim.scenarios import make_scenario

_channels = itertools.count()


class InProcessBench:
    """``params``: the plant's BenchParams (default: the variant's shipped file, load_variant);
    a modified copy (dataclasses.replace) perturbs the plant only - the firmware still loads its
    own calibration of ``variant``. Its ``variant`` field must equal ``variant``."""

    def __init__(self, scenario: str = "upshift-validation", variant: str = "brdct",
                 out_dir: Path | None = None, record: bool = False,
                 params: BenchParams | None = None, bus: str = "virtual", socket_dir: str | None = None,
                 **scenario_kw):
        if params is None:
            params = load_variant(variant)
        elif params.variant != variant:
            raise ValueError(f"InProcessBench: params.variant is {params.variant!r} "
                             f"({params.source}), not variant {variant!r}")
        channel = f"inprocess-{id(self)}-{next(_channels)}"
        # bus: "virtual" (in-process queues) or "brdct_unix" (two sockets in this process, e.g.
        # to measure the firmware tick on the stand-in's send/receive path).
        kw = {"socket_dir": socket_dir} if bus == "brdct_unix" and socket_dir else {}
        self.plant_bus = open_bus(bus, channel, **kw)
        self.fw_bus = open_bus(bus, channel, **kw)
        self.plant_node = CanNode(self.plant_bus, "BENCH")
        self.fw_node = CanNode(self.fw_bus, "TCU")
        self.plant_node.virtual_time = self.fw_node.virtual_time = True
        self.plant = PlantProcess(Bench(params), make_scenario(scenario, **scenario_kw), self.plant_node,
                                  PlantConfig(out_dir=out_dir, record_truth=record and out_dir is not None))
        self.app = build_application(variant, self.fw_node)
        self.fw = TcuProcess(self.app, self.fw_node, FirmwareConfig(out_dir=out_dir if record else None,
                                                                     record_signals=record))
        self.tick = 0
        self.plant.start()

    def step(self, fw_hook=None) -> bool:
        """One lockstep tick; returns False once the scenario has finished. ``fw_hook(tcu)`` is
        called instead of draining the bus and ticking the firmware (for measurements)."""
        k = self.tick
        t = self.plant.bench.t
        if self.plant.begin_tick(k):
            return False
        if fw_hook is None:
            self.fw_node.drain(t)
            self.fw._one_tick(t, k, 0.0)
        else:
            fw_hook(self.fw, t, k)          # the hook drains the bus and ticks the firmware
        self.fw_node.send_tcu_done(k, t)
        self.plant_node.drain(t)
        self.plant.end_tick(k)
        self.tick += 1
        return True

    def run(self, max_ticks: int = 40000, fw_hook=None) -> dict:
        while self.tick < max_ticks and self.step(fw_hook):
            pass
        return self.plant.finish(self.tick, None, 0.0)

    def close(self) -> None:
        # the firmware's signal recording: format and write its last rows (TcuProcess.run does
        # this on its own exit path; in process nobody else closes it)
        if self.fw.signals is not None:
            self.fw.signals.close()
        self.plant_node.close()
        self.fw_node.close()
