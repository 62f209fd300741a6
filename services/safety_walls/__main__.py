"""safety_walls: the only publisher of hrc/<cell>/safety/approved.

The wiring only: the command line (``cli``), then ``main``: the runner's session and policy,
:class:`services.safety_walls.shell.SafetyShell` on it (the pure rule is
``supervisor.SafetySupervisor``), and the shell's heartbeat loop until SIGTERM/SIGINT.
"""

from __future__ import annotations

import sys

from common import runner
from common.runner import EXIT_OK, Launch, Policy, Refusal, Service
from services.safety_walls.config import SafetyConfig
from services.safety_walls.shell import SafetyShell

SERVICE = "safety_walls"
PROG = "hrc-safety-walls"


def main(conf: Launch[SafetyConfig]) -> int:
    """Judge commands and send the heartbeat until SIGTERM/SIGINT; returns the exit code."""
    config = conf.config
    with Service(SERVICE, conf, Policy.cycle(config.realtime, config.rt_priority)) as svc:
        shell = SafetyShell(svc, config)
        svc.announce()
        rt = svc.enter_cycle()
        svc.log("info", "started", epoch=shell.epoch, latched=shell.sup.latched,
                speed=config.cell.limits.speed, walls=str(config.cell.walls), scheduling=rt)
        shell.run()
        svc.log("info", "stopping", approved=shell.sup.approved, vetoed=shell.sup.vetoed)
    return EXIT_OK


def cli(argv: list[str] | None = None) -> int:
    """Entry point of hrc-safety-walls: parse, load, refuse or run."""
    args = runner.parser(PROG, __doc__).parse_args(argv)
    try:
        conf = runner.launch(args, SafetyConfig)
    except Refusal as exc:
        return runner.refuse(PROG, exc)
    return main(conf)


if __name__ == "__main__":
    sys.exit(cli())
