"""controller: one MotionCommand per RobotState, computed inline in the state's Zenoh callback.

The wiring only: the command line (``cli``), then ``main``: the runner's session and policy,
:class:`services.controller.shell.ControllerShell` on it, and a one-second idle loop. The model
starts at rest in quiescence, so a restarted controller resumes without a jump.
"""

from __future__ import annotations

import sys

import msgspec

from common import runner
from common.runner import EXIT_OK, Launch, Policy, Refusal, Service
from core.params import MODEL_NAMES
from services.controller.config import ControllerConfig
from services.controller.shell import ControllerShell

SERVICE = "controller"
PROG = "hrc-controller"


def main(conf: Launch[ControllerConfig]) -> int:
    """Run the controller until SIGTERM/SIGINT; returns the exit code."""
    config = conf.config
    with Service(SERVICE, conf, Policy.cycle(config.realtime, config.rt_priority)) as svc:
        shell = ControllerShell(svc, config)
        svc.announce()
        rt = svc.enter_cycle()
        svc.log("info", "started", model=config.model.model, epoch=shell.epoch,
                payload_mass=shell.core.payload.mass, scheduling=rt, derived=config.derived())
        while not svc.wait(1.0):
            svc.keep_realtime()  # threads Zenoh started since
        svc.log("info", "stopping", commands=shell.seq)
    return EXIT_OK


def cli(argv: list[str] | None = None) -> int:
    """Entry point of hrc-controller: parse, load, refuse or run."""
    parser = runner.parser(PROG, __doc__)
    parser.add_argument("--model", choices=MODEL_NAMES, help="override the config's admittance model")
    args = parser.parse_args(argv)
    try:
        conf = runner.launch(args, ControllerConfig)
    except Refusal as exc:
        return runner.refuse(PROG, exc)
    if args.model:
        cfg = conf.config
        conf = conf.with_config(msgspec.structs.replace(cfg, model=msgspec.structs.replace(cfg.model,
                                                                                           model=args.model)))
    return main(conf)


if __name__ == "__main__":
    sys.exit(cli())
