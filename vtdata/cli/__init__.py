"""The ``vtdata`` command line: one thin module per command, its flags derived from the config dataclasses.

Only the command being run is imported (each pulls in what it needs: the simulator, LeRobot, torch),
so ``vtdata --help`` and an early error stay quick.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

COMMANDS: dict[str, tuple[str, str]] = {
    "record": ("record", "record scripted demonstrations into a LeRobot dataset"),
    "teleop": ("teleop", "teleoperate the robot and record episodes"),
    "info": ("info", "summarize a dataset (and check it with --check)"),
    "tasks": ("tasks", "list the tasks"),
    "tactile-sheet": ("tactile_sheet", "render a contact sheet of tactile images"),
    "view": ("view", "show episodes in Rerun"),
    "convert": ("convert", "convert raw MCAP logs into a LeRobot dataset"),
    "import-rig": ("import_rig", "import real-rig ROS 2 MCAP recordings"),
    "replay": ("replay", "replay an episode's stored actions and compare it with the recording"),
    "upgrade": ("upgrade", "rewrite a dataset of an earlier vtdata into the current layout"),
    "repair": ("repair", "undo an interrupted episode save and check the dataset"),
    "train-encoder": ("train_encoder", "train the offline encoders"),
    "encode": ("encode", "encode a dataset into a latent cache"),
    "train-wm": ("train_wm", "train the world model"),
    "eval-plan": ("eval_plan", "plan with world models in the simulator and report success rates"),
    "eval-policy": ("eval_policy", "run LeRobot policies in the simulator and report success rates"),
    "eval-ranking": ("eval_ranking", "rank CEM candidates in world models' imagination against the simulator"),
    "eval-rollouts": ("eval_rollouts", "score imagined rollouts: object permanence and causal compliance"),
    "study": ("study", "run the CPU-scale planning study end to end (resumable)"),
}


class Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line (``vtdata record: error: ...``; ``--help`` shows the usage)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; the flags of the command named in ``argv`` (all commands' when None) are added."""
    parser = Parser(prog="vtdata", description="Visuo-tactile robot datasets and world models.")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True, parser_class=Parser)
    chosen = None if argv is None else next((a for a in argv if not a.startswith("-")), "")
    for name, (module, text) in COMMANDS.items():
        command = sub.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".")
        if chosen is None or chosen == name:
            importlib.import_module(f"vtdata.cli.{module}").add_arguments(command)
    return parser


def _opens_window(argv: Sequence[str]) -> bool:
    """Whether the command is the keyboard teleop session, whose viewer needs a window (GLFW)."""
    words = [a for a in argv if not a.startswith("-")]
    if not words or words[0] != "teleop":
        return False
    device = "keyboard"
    for i, arg in enumerate(argv):
        if arg == "--device" and i + 1 < len(argv):
            device = argv[i + 1]
        elif arg.startswith("--device="):
            device = arg.split("=", 1)[1]
    return device == "keyboard"


def main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("SVT_LOG", "1")  # keep the AV1 encoder quiet
    argv = list(sys.argv[1:] if argv is None else argv)
    if not _opens_window(argv):  # set before any command module imports MuJoCo (it reads this once)
        os.environ.setdefault("MUJOCO_GL", "egl")
    from teleop.errors import TeleopError
    from vtdata.errors import VtdataError

    try:
        parser = build_parser(argv)
    except (VtdataError, TeleopError) as exc:  # a command's defaults failed to build
        print(f"vtdata: error: {exc}", file=sys.stderr)
        return 2
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # argparse printed its one-line usage error (or --help)
        return int(exit_.code or 0)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    from vtwm.errors import VtwmError

    try:
        return int(args.run(args) or 0)
    except (VtdataError, TeleopError, VtwmError) as exc:
        print(f"vtdata {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"vtdata {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
