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
from core.frames import abc9
from core.identify import IdentifySettings, Procedure
from core.params import MODEL_NAMES
from services.controller.config import ControllerConfig
from services.controller.shell import ControllerShell

SERVICE = "controller"
PROG = "hrc-controller"


IDENTIFY_MIN_RATE_HZ = 200.0  # a settle window needs half the samples a sensor this fast sends


def identify_procedure(config: ControllerConfig, settings: IdentifySettings) -> Procedure:
    """The payload identification for this cell: its cycle, mount, gravity, walls and rotation limits."""
    spec = config.cell
    if spec.payload is None:  # ControllerConfig refuses this already
        raise ValueError("the identification needs a payload block to start from (its gravity)")
    return Procedure(settings, config.model.cycle_s, abc9(*spec.mount.abc), gravity=spec.payload.gravity,
                     walls=spec.walls, sensor_rate_hz=IDENTIFY_MIN_RATE_HZ,
                     rot_speed=spec.limits.rot_speed, rot_a_max=spec.limits.rot_a_max)


def main(conf: Launch[ControllerConfig], identify: IdentifySettings | None = None) -> int:
    """Run the controller until SIGTERM/SIGINT; returns the exit code. With ``identify``: the payload
    identification (core.identify) instead of the admittance model, then holding still."""
    config = conf.config
    with Service(SERVICE, conf, Policy.cycle(config.realtime, config.rt_priority)) as svc:
        procedure = identify_procedure(config, identify) if identify is not None else None
        shell = ControllerShell(svc, config, procedure)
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
    parser.add_argument("--identify", nargs="?", const="{}", metavar="JSON",
                        help="run the payload identification instead of hand-guiding (core.identify); "
                             "JSON: its settings (core.identify.IdentifySettings), e.g. '{\"tilt\": 0.2}'")
    args = parser.parse_args(argv)
    try:
        conf = runner.launch(args, ControllerConfig)
        identify = None if args.identify is None else \
            msgspec.json.decode(args.identify, type=IdentifySettings)
    except Refusal as exc:
        return runner.refuse(PROG, exc)
    except msgspec.ValidationError as exc:
        return runner.refuse(PROG, Refusal(f"--identify: {exc}"))
    except msgspec.DecodeError as exc:
        return runner.refuse(PROG, Refusal(f"--identify: not JSON: {exc}"))
    if args.model:
        cfg = conf.config
        conf = conf.with_config(msgspec.structs.replace(cfg, model=msgspec.structs.replace(cfg.model,
                                                                                           model=args.model)))
    return main(conf, identify)


if __name__ == "__main__":
    sys.exit(cli())
