"""Arguments that several ``sunlit`` subcommands share, in a module that imports nothing, so that registering
a command never imports the module that runs it."""

from __future__ import annotations


def add_train_arguments(parser, presets: str, data_help: str = "datagen dataset folders") -> None:
    """The arguments every ``sunlit train <model>`` takes."""
    parser.add_argument("config", nargs="?", help="YAML over the preset's values")
    parser.add_argument("--preset", default=None, help=presets)
    parser.add_argument("--data", nargs="+", required=True, help=data_help)
    parser.add_argument("--out", required=True, help="run folder")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out from last.pt (with the same configuration and data)")
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), default=None,
                        help="where to train: auto (default: a CUDA GPU when torch sees one, with bfloat16 mixed "
                             "precision; else the CPU, in fp32), cpu or cuda")
