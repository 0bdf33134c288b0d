"""``sunlit train intrinsic``, ``sunlit eval intrinsic`` and ``sunlit decompose``."""

from __future__ import annotations

from estimator.cli_args import add_train_arguments


def register(sub, groups: dict) -> None:
    """``sunlit train intrinsic``, ``sunlit eval intrinsic`` (into the groups ``estimator.cli_estimate``
    made) and ``sunlit decompose``."""
    t = groups["train"].add_parser(
        "intrinsic", help="the Chapter 3 U-Net Siamese intrinsic decomposition",
        description="Siamese triplet training (Eq. 3.1 + Eq. 3.2) on datagen triplets. Writes config.yaml, "
                    "log.csv (every loss term), last.pt, best.pt, summary.json and model.onnx (of best.pt) into --out.")
    add_train_arguments(t, "compact (default, CPU), paper (288x288 U-Net), tiny (tests)", "datagen triplet datasets")
    t.set_defaults(func=cmd_train)
    e = groups["eval"].add_parser("intrinsic", help="Table 3.1 statistics and decomposition errors",
                                         description="Evaluate an intrinsic checkpoint per dataset and split.")
    e.add_argument("--checkpoint", required=True,
                   help="the run's best.pt (a torch checkpoint with its training settings; needs sunlit[train])")
    e.add_argument("--data", nargs="+", required=True,
                   help="datagen triplet datasets (sunlit render intrinsic/recipes/...), each split by its index")
    e.add_argument("--out", default="eval-intrinsic",
                   help="report folder: report.json, the cumulative error plot and decomposition grids "
                        "(default eval-intrinsic)")
    e.add_argument("--record-card", action="store_true",
                   help="write the validation and test figures into the card beside the checkpoint (model.json)")
    e.set_defaults(func=cmd_eval)
    d = sub.add_parser("decompose", help="albedo, shading and sun estimate for images (Chapter 3 model)",
                       description="Write <name>_albedo/_shading (.exr and .png) and decompose.json (the sun in "
                                   "each image's camera frame). Uses the shipped compact model unless --checkpoint "
                                   "names another.")
    d.add_argument("images", nargs="+", help="sRGB images (.png, .jpg) or linear .exr")
    d.add_argument("--checkpoint", help="a run's model.onnx (beside its model.json) or best.pt (needs sunlit[train]); "
                                        "default: the shipped intrinsic-compact model")
    d.add_argument("--out", required=True, help="folder for the albedo and shading images and decompose.json")
    d.set_defaults(func=cmd_decompose)


def cmd_train(args) -> int:
    from estimator.training import run_train_command

    from .train import load_config, train

    return run_train_command(args, load_config, train)


def cmd_eval(args) -> int:
    import os
    from pathlib import Path

    from estimator.core.errors import InputError
    from estimator.outputs import check_output_dir

    out = check_output_dir(args.out, "--out")
    if any(os.path.realpath(d) == str(out) for d in args.data):
        raise InputError(f"--out: {args.out} is also a --data folder; write the report into a folder of its own")
    card = Path(args.checkpoint).parent / "model.json"
    if args.record_card and not card.is_file():  # before the evaluation, not after it
        raise InputError(f"--record-card: no card {card} (train the run to its end first)")
    from .evaluate import evaluate, record_card

    report = evaluate(args.checkpoint, args.data, args.out)
    print(report["text"])
    if args.record_card:
        record_card(report, card)
        print(f"recorded the validation and test figures in {card}")
    return 0


def cmd_decompose(args) -> int:
    from estimator.outputs import check_output_dir

    check_output_dir(args.out, "--out")
    from .evaluate import decompose

    results = decompose(args.images, args.checkpoint, args.out)
    for r in results:
        print(f"{r['image']}: sun_camera {[round(x, 4) for x in r['sun_camera']]}")
    print(f"wrote {args.out} (model: {results[0]['model']})")
    return 0
