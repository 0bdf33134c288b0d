"""``sunlit estimate``, ``sunlit train single`` and ``sunlit eval estimator``."""

from __future__ import annotations

import json

from .cli_args import add_train_arguments
from .core.defaults import CROPS_PER_FRAME
from .core.errors import InputError

# Registering these commands imports nothing heavy (numpy, the models, the training loop): each command's
# modules are imported by the command when it runs, so the other commands start fast.


def register(sub, groups: dict) -> None:
    """``estimate``, ``train`` and ``eval``; ``groups["train"]`` and ``groups["eval"]`` take the other packages'
    ``sunlit train <model>`` and ``sunlit eval <model>`` subcommands."""
    e = sub.add_parser(
        "estimate", help="estimate the sun direction from footage (folder of frames, image or video)",
        description="Estimate one sun direction for a sequence, with how sure it is. The default (auto) "
                    "fuses a shipped network (the four-stage method of Sec. 4.2.1 or the end-to-end model of "
                    "Sec. 4.2.2) with physical cues read from the frames: the sun disc, its glare and a fit of "
                    "the sky's brightness gradient (docs/cues.md); it prints each cue, a confidence and, when "
                    "the cues disagree or none is informative, why the answer is uncertain. Without --poses the "
                    "camera is taken as static and the world frame is the first frame's camera frame. Formats: "
                    "docs/formats.md.")
    e.add_argument("path", help="folder of frames, one image, or a video file")
    e.add_argument("--poses", help="poses.json with R_world_from_camera per frame (docs/formats.md); PATH must hold the same frames")
    e.add_argument("--hfov", type=float, help="horizontal field of view in degrees (overrides poses.json)")
    e.add_argument("--method", choices=["four-stage", "e2e", "fused", "auto"], default="auto",
                   help="four-stage (Sec. 4.2.1), e2e (the Transformer of Sec. 4.2.2, which also estimates the "
                        "Lalonde-Matthews sky), fused (a network plus the physical cues: the visible sun and a "
                        "Preetham fit of the sky, with a confidence and an 'uncertain' flag) or auto (default: "
                        "the method that the shipped fusion card names as its default, chosen on validation "
                        "footage; see docs/cues.md)")
    e.add_argument("--network", choices=["four-stage", "e2e"],
                   help="fused: the network whose vote the cues are fused with (default: the fusion card's)")
    e.add_argument("--model", help="model file: .onnx (ONNX Runtime) or a training checkpoint .pt (torch); "
                                   "default: the shipped model")
    e.add_argument("--json", dest="json_out", help="write the result as JSON to this file")
    e.add_argument("--seed", type=int, default=0, help="seed of the crop sampling (default 0)")
    e.add_argument("--crops", type=int, default=CROPS_PER_FRAME,
                   help=f"four-stage: crops per frame (default {CROPS_PER_FRAME}); e2e uses the model's own count")
    e.add_argument("--max-frames", type=int, default=64,
                   help="frames to sample at most (default 64; e2e uses the model's frame count, at most 16, "
                        "spread over these)")
    e.add_argument("--plot", help="write a PNG of the per-frame estimates and the result on the sky")
    e.add_argument("--allow-unposed", action="store_true",
                   help="with --poses: use only the frames that have a pose when PATH holds more (a warning counts "
                        "the dropped ones); without it such footage is refused")
    e.set_defaults(func=cmd_estimate)

    t = sub.add_parser("train", help="train a model", description="Train one of the project's models.")
    train_sub = groups["train"] = t.add_subparsers(dest="model_kind", metavar="MODEL", required=True)
    ts = train_sub.add_parser(
        "single", help="the single-image sun network of the four-stage method",
        description="Train the single-image network on crops cut from datagen panoramas and sequences. "
                    "Writes config.yaml, log.csv, last.pt, best.pt, model.onnx and model.json into --out.")
    add_train_arguments(ts, "compact (default, CPU), paper (Sec. 4.3.1), tiny (tests)")
    ts.set_defaults(func=cmd_train_single)
    te = train_sub.add_parser(
        "e2e", help="the end-to-end spatio-temporal Transformer (Sec. 4.2.2)",
        description="Train the end-to-end model on sequences cut from datagen panoramas and on datagen sequences: "
                    "k frames x n crops as tokens, cyclic positional encoding, Transformer, Lalonde-Matthews "
                    "parameters, L_light = L_sun + L_param. Writes config.yaml, log.csv, last.pt, best.pt, "
                    "model.onnx and model.json into --out. Ablations: loss, posenc, frames, crops_per_frame.")
    add_train_arguments(te, "compact (default, CPU), paper (Sec. 4.2.2), tiny (tests)")
    te.set_defaults(func=cmd_train_e2e)
    tp = train_sub.add_parser(
        "soup", help="average the weights of finished runs of one model (a uniform weight soup)",
        description="Average the best.pt weights of two or more finished training runs of one model (fine-tuned "
                    "from the same network with other seeds) and export the result like a run: model.onnx, "
                    "model.json (with the members in its 'soup' block) and best.pt in --out.")
    tp.add_argument("runs", nargs="+", help="training run folders (or their .pt files)")
    tp.add_argument("--out", required=True, help="folder for model.onnx, model.json and best.pt")
    tp.set_defaults(func=cmd_train_soup)

    v = sub.add_parser("eval", help="evaluate a model", description="Evaluate one of the project's models.")
    eval_sub = groups["eval"] = v.add_subparsers(dest="eval_kind", metavar="MODEL", required=True)
    ve = eval_sub.add_parser(
        "estimator", help="sun estimation on datagen sequences (Table 4.3, Fig. 4.11 analogues)",
        description="Run the estimator on datagen sequences and report single-image, spatial and "
                    "spatio-temporal errors, the aggregation ablation, a naive baseline, and cumulative plots.")
    ve.add_argument("--data", nargs="+", required=True,
                    help="datagen dataset folders holding sequences, or panoramas (8-frame sequences are cut "
                         "from each, Sec. 4.3.2)")
    ve.add_argument("--panorama-every", type=int, default=1,
                    help="use every N-th panorama by index (10 = the training run's validation split)")
    ve.add_argument("--model", help="model file (default: the shipped model)")
    ve.add_argument("--method", choices=["four-stage", "e2e", "fused"], default="four-stage",
                    help="four-stage (default), e2e (adds per-token spread, sky-parameter RMSE and sky "
                         "hemisphere pictures) or fused (both networks, each physical cue and both fusions, by "
                         "elevation band, static/moving camera and sun in view, with the confidence's rank "
                         "correlation; shipped models only)")
    ve.add_argument("--calibrate", action="store_true",
                    help="with --method fused on the validation split: choose the fusion's calibration")
    ve.add_argument("--out", default="eval-estimator", help="report folder (default eval-estimator)")
    ve.add_argument("--crops", type=int, default=CROPS_PER_FRAME, help=f"crops per frame (default {CROPS_PER_FRAME})")
    ve.add_argument("--seed", type=int, default=0)
    ve.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS",
                    help="run the sequences as Ray tasks (the sunlit[ray] extra); without ADDRESS a local Ray "
                         "instance is started, with one the cluster is joined (same figures either way)")
    ve.add_argument("--record-fusion-card", choices=["validation", "test"],
                    help="with --method fused: propose the fusion card and each network's card with this "
                         "split's figures (validation, with --calibrate, also chooses the calibration and the "
                         "default method; test chooses nothing): written beside the report as proposed-*.json "
                         "with the difference from the shipped cards printed; shipping one is copying it over "
                         "estimator/assets/ and committing it")
    ve.add_argument("--fusion-card", metavar="FILE",
                    help="with --method fused: evaluate with this fusion card (e.g. the validation run's "
                         "proposed-fusion.json) instead of the shipped one, so that the test split is scored "
                         "with the calibration that validation chose before anything is shipped")
    ve.set_defaults(func=cmd_eval_estimator)


def cmd_estimate(args) -> int:
    import time

    import numpy as np

    from .checkpoints import load_model, model_method
    from .core.fusion import describe_cues, plan_method, run_estimate
    from .core.inference import card_work_width
    from .footage import eprint, load_footage
    from .outputs import PendingOutputs, check_output_file

    t_start = time.perf_counter()
    for path, flag in ((args.json_out, "--json"), (args.plot, "--plot")):  # before any work
        if path:
            check_output_file(path, flag)
    network, fused = plan_method(args.method, model_method(args.model) if args.model else None, args.network)
    if network == "e2e":
        from .checkpoints import load_e2e_model

        model = load_e2e_model(args.model)
    else:
        model = load_model(args.model)
    work_width = card_work_width(model)
    t_model = time.perf_counter()
    footage = load_footage(args.path, args.poses, args.hfov, work_width=work_width, max_frames=args.max_frames,
                           warn=eprint, allow_unposed=args.allow_unposed)
    t_decode = time.perf_counter()
    res = run_estimate(footage, network, model, fused, args.seed, args.crops)
    res.model = str(args.model) if args.model else res.model
    res.timings = {"load_model_s": t_model - t_start, "decode_s": t_decode - t_model, **res.timings,
                   "total_s": time.perf_counter() - t_start}
    print(f"sun: elevation {res.elevation_deg:.1f} deg, azimuth {res.azimuth_deg:.1f} deg, spread "
          f"{res.spread_deg:.1f} deg over {len(res.frames)} frames ({'static camera' if footage.static else 'posed'})")
    print(f"sun_world: [{', '.join(f'{x:.4f}' for x in res.sun_world)}] ({res.method}"
          f"{' with ' + res.network_method if fused else ''}, {res.model})")
    if footage.static and all(np.allclose(R, np.eye(3)) for R in footage.poses):
        from .core.cues import level_pose
        from .core.geometry import elevation_azimuth

        el, rel = elevation_azimuth(level_pose() @ np.asarray(res.sun_world))
        print(f"static camera, no poses: the world is the first frame's camera frame; if the camera is level, "
              f"the sun is {float(el):.1f} deg above the horizon and {((float(rel) + 180) % 360) - 180:+.1f} deg "
              f"right of the view direction")
    if fused:
        for line in describe_cues(res):
            print(line)
    if res.sky:
        k = res.sky
        print(f"sky: turbidity {k['turbidity']:.2f}, beta {k['beta']:.1f}, kappa {k['kappa']:.4f}, w_sun "
              f"[{', '.join(f'{x:.4g}' for x in k['w_sun'])}], w_sky [{', '.join(f'{x:.3g}' for x in k['w_sky'])}]")
    out = res.as_json()
    if footage.skipped:
        out["skipped"] = [{"image": n, "reason": r} for n, r in footage.skipped]
    with PendingOutputs() as pending:  # both files land together, or neither does
        if args.json_out:
            pending.stage(args.json_out, "--json").write_text(json.dumps(out, indent=2))
        if args.plot:
            from .plots import plot_sequence_estimate

            plot_sequence_estimate(res, pending.stage(args.plot, "--plot"))
        pending.commit()
    for path in (args.json_out, args.plot):
        if path:
            print(f"wrote {path}")
    return 0


def cmd_train_single(args) -> int:
    from .train_single import load_train_config, train
    from .training import run_train_command

    return run_train_command(args, load_train_config, train)


def cmd_train_e2e(args) -> int:
    from .train_e2e import load_train_config, train
    from .training import run_train_command

    return run_train_command(args, load_train_config, train)


def cmd_train_soup(args) -> int:
    from .outputs import check_output_dir
    from .soup import make_soup

    check_output_dir(args.out, "--out")
    make_soup(args.runs, args.out)
    return 0


def cmd_eval_estimator(args) -> int:
    from .evaluate import evaluate_sequences
    from .outputs import check_output_dir

    check_output_dir(args.out, "--out")

    if args.method == "fused":
        from .eval_fused import evaluate_fused

        if args.model or args.ray:
            raise InputError("--method fused: evaluates the shipped models here (no --model, no --ray)")
        report = evaluate_fused(args.data, args.out, args.seed, calibrate=args.calibrate,
                                record=args.record_fusion_card, card_path=args.fusion_card)
        print(report["text"])
        return 0
    if args.calibrate or args.fusion_card:
        raise InputError("--calibrate, --fusion-card: only with --method fused")

    report = evaluate_sequences(args.data, args.model, args.out, args.crops, args.seed,
                                panorama_every=args.panorama_every, method=args.method,
                                ray_address=args.ray)
    print(report["text"])
    return 0
