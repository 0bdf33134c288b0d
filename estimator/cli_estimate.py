"""``sunlit estimate``, ``sunlit train single`` and ``sunlit eval estimator``."""

from __future__ import annotations

import json
from pathlib import Path

from .bounds import MAX_CROPS, int_arg, seed_arg
from .cli_args import add_train_arguments
from .core.defaults import CROPS_PER_FRAME, DEFAULT_CLICK_PX, MAX_CLICK_PX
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
    e.add_argument("--hfov", type=float, help="horizontal field of view in degrees, between 1 and 179 (overrides "
                                               "poses.json; without either, a photo's EXIF 35 mm equivalent focal "
                                               "length is used)")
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
    e.add_argument("--seed", type=seed_arg(), default=0, help="seed of the crop sampling (default 0)")
    e.add_argument("--crops", type=int_arg(1, MAX_CROPS), default=None,
                   help=f"four-stage: crops per frame (default {CROPS_PER_FRAME}, at most {MAX_CROPS}); refused where the network is "
                        f"the end-to-end model, which uses its own count")
    e.add_argument("--max-frames", type=int_arg(1), default=64,
                   help="frames to sample at most (default 64; e2e uses the model's frame count, at most 16, "
                        "spread over these)")
    e.add_argument("--plot", help="write a PNG of the per-frame estimates and the result on the sky")
    e.add_argument("--shadow", action="append", metavar="FRAME:BX,BY:TX,TY:SX,SY",
                   help="a vertical object's foot (base), its top and the tip of its shadow on flat ground, in "
                        "that frame's pixels (origin top-left, x right, y down); FRAME is the image name as in "
                        "poses.json, or its index. Repeatable; each becomes the 'shadow' cue of the fused "
                        "estimate (docs/shadow.md). Without --poses the camera is taken as level")
    e.add_argument("--click-px", type=float,
                   help=f"with --shadow: the precision of each clicked coordinate in pixels, one standard "
                        f"deviation, 0 to {MAX_CLICK_PX:g} (default {DEFAULT_CLICK_PX:g})")
    e.add_argument("--location", metavar="LAT,LON",
                   help="where the footage was shot (degrees, north and east positive): with --time, the solar "
                        "position fixes the sun's elevation and the footage gives its azimuth, hence north")
    e.add_argument("--time", metavar="ISO",
                   help="when it was shot, ISO 8601 with its UTC offset (e.g. 2024-06-21T09:30:00+02:00)")
    e.add_argument("--place-time-from-footage", action="store_true",
                   help="read the place and time missing from --location/--time from the footage: photos' EXIF "
                        "(GPS, DateTimeOriginal with its offset) or a phone movie's location and creation_time")
    e.add_argument("--assume-static", action="store_true",
                   help="without --poses: take the camera as static without looking for camera motion (by "
                        "default the frames' rotations are estimated from their features when it moved)")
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
    tsh = train_sub.add_parser(
        "shadow-edges", help="the cast-shadows cue's edge classifier (from datagen's shading and normal passes)",
        description="Label every strong edge below the horizon of rendered sequences from their shading and "
                    "normal passes (a shadow's boundary: the shading steps as the image does, on one surface; "
                    "not: albedo edges, outlines, folds), fit a small perceptron on the frames' pixels alone "
                    "and write its card (the weights, the threshold and its held-out precision and recall; "
                    "every 6th sequence is held out). Render the data with "
                    "estimator/recipes/shadow-edge-sequences.yaml; the shipped card is estimator/assets/shadow_edges.json.")
    tsh.add_argument("--data", nargs="+", required=True, help="datagen sequence folders with shading and normals")
    tsh.add_argument("--out", required=True, help="the classifier card to write (.json)")
    tsh.add_argument("--seed", type=seed_arg(), default=0)
    tsh.set_defaults(func=cmd_train_shadow_edges)

    v = sub.add_parser("eval", help="evaluate a model", description="Evaluate one of the project's models.")
    eval_sub = groups["eval"] = v.add_subparsers(dest="eval_kind", metavar="MODEL", required=True)
    ve = eval_sub.add_parser(
        "estimator", help="sun estimation on datagen sequences (Table 4.3, Fig. 4.11 analogues)",
        description="Run the estimator on datagen sequences and report single-image, spatial and "
                    "spatio-temporal errors, the aggregation ablation, a naive baseline, and cumulative plots.")
    ve.add_argument("--data", nargs="+", required=True,
                    help="datagen dataset folders holding sequences, or panoramas (8-frame sequences are cut "
                         "from each, Sec. 4.3.2)")
    ve.add_argument("--panorama-every", type=int_arg(1), default=1,
                    help="use every N-th panorama by index (10 = the training run's validation split)")
    ve.add_argument("--model", help="model file (default: the shipped model)")
    ve.add_argument("--method", choices=["four-stage", "e2e", "fused"], default="four-stage",
                    help="four-stage (default), e2e (adds per-token spread, sky-parameter RMSE and sky "
                         "hemisphere pictures) or fused (both networks, each physical cue and both fusions, by "
                         "elevation band, static/moving camera and sun in view, with the confidence's rank "
                         "correlation; shipped models only)")
    ve.add_argument("--paths", default="random", type=paths_arg,
                    help="with --method fused: the footage cut from each panorama, comma-separated: random "
                         "(eight views around the sky, default), pan (a continuous 50-100 deg pan with its poses), "
                         "static (a locked-off plate without poses); pans and plates see the sun in a third "
                         "of the panoramas, and the report gives every figure by camera kind and sun in view")
    ve.add_argument("--calibrate", action="store_true",
                    help="with --method fused on the validation split: choose the fusion's calibration")
    ve.add_argument("--out", default="eval-estimator", help="report folder (default eval-estimator)")
    ve.add_argument("--crops", type=int_arg(1, MAX_CROPS), default=CROPS_PER_FRAME,
                    help=f"crops per frame (default {CROPS_PER_FRAME}, at most {MAX_CROPS})")
    ve.add_argument("--seed", type=seed_arg(), default=0)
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
    ve.add_argument("--scene-cue-data", nargs="+", default=(), metavar="DIR",
                    help="with --method fused --calibrate: folders of other scene families (e.g. panoramas of the "
                         "training families) whose pieces calibrate the cues read from the scene (the cast "
                         "shadows) as well, so that they are trusted as they fare across scenes")
    ve.set_defaults(func=cmd_eval_estimator)


def paths_arg(text: str) -> tuple[str, ...]:
    """``--paths``: comma-separated footage kinds of :data:`estimator.panoseq.PATH_KINDS`."""
    import argparse

    from .panoseq import PATH_KINDS

    kinds = tuple(dict.fromkeys(k.strip() for k in text.split(",") if k.strip()))
    bad = [k for k in kinds if k not in PATH_KINDS]
    if bad or not kinds:
        raise argparse.ArgumentTypeError(f"expected some of {', '.join(PATH_KINDS)} separated by commas, got {text!r}")
    return kinds


def cmd_estimate(args) -> int:
    import time

    import numpy as np

    from .checkpoints import load_model, model_method
    from .core.fusion import describe_cues, plan_method, run_estimate
    from .core.inference import card_work_width
    from .core.shadow import parse_shadow_spec
    from .footage import eprint, load_footage
    from .outputs import PendingOutputs, check_output_file

    t_start = time.perf_counter()
    from .footage import footage_inputs
    from .outputs import check_distinct
    from .plots import PLOT_SUFFIXES

    for path, flag in ((args.json_out, "--json"), (args.plot, "--plot")):  # before any work
        if path is not None:
            check_output_file(path, flag, PLOT_SUFFIXES if flag == "--plot" else None)
    check_distinct([(args.json_out, "--json"), (args.plot, "--plot")],  # no output onto an input, or onto another
                   footage_inputs(args.path, args.poses) + model_inputs(args.model, "--model"))
    shadows = [parse_shadow_spec(t) for t in args.shadow or []]
    if args.click_px is not None and not shadows:
        raise InputError("--click-px: the precision of clicked shadows; give --shadow too")
    click_px = DEFAULT_CLICK_PX if args.click_px is None else args.click_px
    if not (0 <= click_px <= MAX_CLICK_PX):  # NaN fails too
        raise InputError(f"--click-px: must be a number of pixels from 0 to {MAX_CLICK_PX:g}, got {args.click_px}")
    place = _place_time_args(args)
    hfov = args.hfov
    if hfov is None and not args.poses:  # the focal length a photo records (movies record none)
        from .footage import VIDEO_EXTS
        from .metadata import footage_metadata

        photos = Path(args.path).exists() and Path(args.path).suffix.lower() not in VIDEO_EXTS
        meta_hfov = footage_metadata(args.path).get("hfov_deg") if photos else None
        if meta_hfov:
            hfov = meta_hfov
            eprint(f"warning: no --hfov: {hfov:.1f} deg from the footage's 35 mm equivalent focal length (EXIF)")
    network, fused = plan_method(args.method, model_method(args.model) if args.model else None, args.network)
    if shadows and not fused:
        if args.method != "auto":
            raise InputError(f"--shadow: a shadow is a cue of the fused estimate; use --method fused (with "
                             f"--network {network}) or auto, not {args.method}")
        fused = True
    _honour_or_refuse(args, network)
    if network == "e2e":
        from .checkpoints import load_e2e_model

        model = load_e2e_model(args.model)
    else:
        model = load_model(args.model)
    work_width = card_work_width(model)
    t_model = time.perf_counter()
    footage = load_footage(args.path, args.poses, hfov, work_width=work_width, max_frames=args.max_frames,
                           warn=eprint, allow_unposed=args.allow_unposed, register=not args.assume_static)
    t_decode = time.perf_counter()
    if shadows and footage.pose_source != "given":
        what = ("the camera is taken as level, or tilted as little as its sky requires" if footage.static else
                "the average camera is taken as level (its rotations come from the frames)")
        eprint(f"warning: --shadow without --poses: {what}; the shadow's elevation and azimuth are only as good as "
               f"that assumption")
    res = run_estimate(footage, network, model, fused, args.seed, args.crops, shadows=shadows,
                       click_px=click_px)
    res.model = str(args.model) if args.model else res.model
    res.timings = {"load_model_s": t_model - t_start, "decode_s": t_decode - t_model, **res.timings,
                   "total_s": time.perf_counter() - t_start}
    level = None
    if footage.pose_source != "given":  # the world is the first frame's camera frame: no up, no north
        from .core.four_stage import in_world_frame
        from .core.fusion import cue_poses
        from .core.geometry import elevation_azimuth

        if footage.R_level_from_world is not None:  # estimated poses, leveled: back to the first camera's frame
            res = in_world_frame(res, footage.R_level_from_world.T)
            L = footage.R_level_from_world
        else:
            _, L = cue_poses(footage)
        el, az = elevation_azimuth(L @ np.asarray(res.sun_world))
        _, az_view = elevation_azimuth(L @ np.array([0.0, 0.0, -1.0]))  # the first frame's view direction
        rel = ((float(az) - float(az_view) + 180) % 360) - 180
        level = {"elevation_deg": float(el), "azimuth_deg": rel % 360, "R_level": L, "tilt_deg": 0.0}
        res.elevation_deg, res.azimuth_deg = level["elevation_deg"], level["azimuth_deg"]
        what = "if the average camera is level"
        if footage.static:
            from .core.cues import level_pose
            from .core.geometry import rotation_angle_deg

            tilt = rotation_angle_deg(L @ level_pose().T)
            what = (f"if the camera leans {tilt:.0f} deg from level (as little as its sky requires)"
                    if tilt >= 1.0 else "if the camera is level")
            level["tilt_deg"] = tilt
        side = f"{abs(rel):.1f} deg {'right' if rel >= 0 else 'left'} of" if round(abs(rel), 1) else "straight along"
        print(f"no poses ({footage.pose_source}): the world is the first frame's camera frame; {what}, the sun is "
              f"{float(el):.1f} deg above the horizon and {side} the first frame's view direction (the "
              f"elevation_deg and azimuth_deg below and in the JSON, the azimuth clockwise from that direction)")
    placement = None
    if place:
        placement = _place(res, footage, level, *place)
        print(f"place and time: the sun stands {placement['solar_elevation_deg']:.1f} deg high (the footage said "
              f"{placement['footage_elevation_deg']:.1f}); its azimuth from the footage puts true north "
              f"{placement['north_deg']:.1f} deg clockwise from {placement['north_reference']}")
    print(f"sun: elevation {res.elevation_deg:.1f} deg, azimuth {res.azimuth_deg:.1f} deg, spread "
          f"{res.spread_deg:.1f} deg over {len(res.frames)} frame{'s' if len(res.frames) != 1 else ''} (poses: "
          f"{footage.pose_source})")
    print(f"sun_world: [{', '.join(f'{x:.4f}' for x in res.sun_world)}] ({res.method}"
          f"{' with ' + res.network_method if fused else ''}, {res.model})")
    if fused:
        for line in describe_cues(res):
            print(line)
    if res.sky:
        k = res.sky
        print(f"sky: turbidity {k['turbidity']:.2f}, beta {k['beta']:.1f}, kappa {k['kappa']:.4f}, w_sun "
              f"[{', '.join(f'{x:.4g}' for x in k['w_sun'])}], w_sky [{', '.join(f'{x:.3g}' for x in k['w_sky'])}]")
    out = res.as_json()
    out["pose_source"] = footage.pose_source
    if level is not None:
        out["elevation_reference"] = ("above the horizon of a level camera (assumed), tilted by assumed_tilt_deg "
                                      "as its sky requires" if footage.static else
                                      "above the horizon of the average camera, taken to be level")
        if footage.static:
            out["assumed_tilt_deg"] = round(float(level["tilt_deg"]), 2)
        out["azimuth_reference"] = "clockwise from the first frame's view direction (no north without poses)"
    if footage.registration:
        out["registration"] = footage.registration
    if placement:
        out["placement"] = placement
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


def _place_time_args(args):
    """(latitude, longitude, aware time) from --location, --time and, with --place-time-from-footage, the
    footage's own metadata; None when no place and time are asked for. Checked before any work."""
    from .core.solar import parse_time
    from .footage import eprint

    if not (args.location or args.time or args.place_time_from_footage):
        return None
    lat = lon = when = None
    if args.location:
        parts = args.location.split(",")
        try:
            lat, lon = (float(x) for x in parts)
        except ValueError:
            raise InputError(f"--location: {args.location!r} is not LAT,LON in degrees (e.g. 48.8584,2.2945)") from None
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise InputError(f"--location: {args.location} is outside latitude [-90, 90], longitude [-180, 180]")
    if args.time:
        when = parse_time(args.time)
    if args.place_time_from_footage and (lat is None or when is None):
        from .metadata import footage_metadata

        meta = footage_metadata(args.path)
        if lat is None and "latitude" in meta:
            lat, lon = meta["latitude"], meta["longitude"]
            eprint(f"place from the footage's metadata: {lat:.5f}, {lon:.5f}")
        if when is None and "time" in meta:
            when = parse_time(meta["time"])
            eprint(f"time from the footage's metadata: {when.isoformat()}")
    if lat is None or when is None:
        missing = " and ".join(n for n, v in (("the place (--location)", lat), ("the time (--time)", when))
                               if v is None)
        where = " (the footage records none)" if args.place_time_from_footage else ""
        if args.place_time_from_footage and lat is None and meta.get("no_fix"):
            where = " (the footage records 0, 0, a GPS receiver's placeholder for no fix)"
        if args.place_time_from_footage and when is None and meta.get("local_time"):
            where = (f" (the footage records {meta['local_time']} without its UTC offset: give --time "
                     f"{meta['local_time']}+HH:MM)")
        raise InputError(f"place and time: {missing} missing{where}; both fix the sun's elevation")
    from .core.solar import solar_position

    pos = solar_position(lat, lon, when)
    if pos.elevation_deg <= 0:  # refused before any work
        raise InputError(f"place and time: the sun is {-pos.elevation_deg:.1f} deg below the horizon at {lat}, "
                         f"{lon} on {when.isoformat()}; check the time and its UTC offset")
    return lat, lon, when, pos


def _place(res, footage, level, lat, lon, when, pos) -> dict:
    """The solar position's elevation at the footage's azimuth (core.world.place_sun), in the frame where up is
    known (the level frame without poses), and north with what it is measured from."""
    import numpy as np

    from .core.geometry import elevation_azimuth, sun_vector
    from .core.world import place_sun

    footage_el = float(res.elevation_deg)
    if level is None:  # given poses: the world is level, azimuths are the scene's (clockwise from +Y)
        pl = place_sun(res.sun_world, pos.elevation_deg, pos.azimuth_deg)
        res.sun_world = np.asarray(pl.sun_world)
        res.elevation_deg, ref = pl.solar_elevation_deg, "the scene's +Y"
        north = pl.north_deg
    else:  # unposed: elevation_deg/azimuth_deg are the level camera's, azimuth from the first view direction
        north = float((res.azimuth_deg - pos.azimuth_deg) % 360.0)
        L = level["R_level"]
        _, az_level = elevation_azimuth(L @ np.asarray(res.sun_world))
        res.sun_world = L.T @ sun_vector(pos.elevation_deg, float(az_level))
        res.elevation_deg, ref = pos.elevation_deg, "the first frame's view direction"
    return {"latitude": lat, "longitude": lon, "time": when.isoformat(), "solar_elevation_deg": pos.elevation_deg,
            "solar_azimuth_deg": pos.azimuth_deg, "footage_elevation_deg": footage_el,
            "north_deg": north, "north_reference": ref}


def _honour_or_refuse(args, network: str) -> None:
    """Options that would do nothing here are refused, not ignored; ``--crops`` gets its default."""
    from .core.defaults import CROPS_PER_FRAME

    if args.crops is not None and network == "e2e":
        raise InputError(f"--crops: the network here is the end-to-end model (--method {args.method}), which cuts its "
                         f"own crops per frame; --crops sets the four-stage network's count: drop it or pass "
                         f"--method four-stage")
    if args.allow_unposed and not args.poses:
        raise InputError("--allow-unposed: only with --poses (it lets PATH hold frames that the poses file leaves out)")
    if args.crops is None:
        args.crops = CROPS_PER_FRAME


def model_inputs(path, flag: str) -> list:
    """A model file and the card beside it, as inputs for :func:`estimator.outputs.check_distinct`."""
    if not path:
        return []
    from pathlib import Path

    return [(Path(path), flag), (Path(path).with_suffix(".json"), f"{flag} card")]


def cmd_train_single(args) -> int:
    from .train_single import load_train_config, train
    from .training import run_train_command

    return run_train_command(args, load_train_config, train)


def cmd_train_e2e(args) -> int:
    from .train_e2e import load_train_config, train
    from .training import run_train_command

    return run_train_command(args, load_train_config, train)


def cmd_train_soup(args) -> int:
    from pathlib import Path

    from .outputs import check_distinct, check_output_dir
    from .soup import make_soup

    out = check_output_dir(args.out, "--out")
    runs = [Path(r) for r in args.runs]  # a run's best.pt and card are inputs: --out must not be one of the runs
    check_distinct([(out / n, "--out") for n in ("model.onnx", "best.pt", "model.json")],
                   [(r / "best.pt" if r.is_dir() else r, "run") for r in runs]
                   + [((r if r.is_dir() else r.parent) / "model.json", "run card") for r in runs])
    make_soup(args.runs, args.out)
    return 0


def cmd_train_shadow_edges(args) -> int:
    from .outputs import check_output_file
    from .shadow_edges import train_shadow_edges

    out = check_output_file(args.out, "--out", suffixes=(".json",))
    train_shadow_edges(args.data, out, seed=args.seed)
    return 0


def cmd_eval_estimator(args) -> int:
    import os

    from .evaluate import evaluate_sequences
    from .outputs import check_output_dir

    out = check_output_dir(args.out, "--out")
    if any(os.path.realpath(d) == str(out) for d in args.data):
        raise InputError(f"--out: {args.out} is also a --data folder; write the report into a folder of its own")

    if args.method == "fused":
        from .eval_fused import evaluate_fused

        if args.model or args.ray:
            raise InputError("--method fused: evaluates the shipped models here (no --model, no --ray)")
        if args.scene_cue_data and not args.calibrate:
            raise InputError("--scene-cue-data: only with --calibrate (it calibrates the scene cues)")
        same = {os.path.realpath(d) for d in args.data} & {os.path.realpath(d) for d in args.scene_cue_data}
        if same:
            raise InputError(f"--scene-cue-data: {sorted(same)[0]} is also a --data folder; other scene families only")
        report = evaluate_fused(args.data, args.out, args.seed, calibrate=args.calibrate,
                                record=args.record_fusion_card, card_path=args.fusion_card, paths=args.paths,
                                scene_cue_data=args.scene_cue_data)
        print(report["text"])
        return 0
    if args.calibrate or args.fusion_card or args.paths != ("random",) or args.scene_cue_data:
        raise InputError("--calibrate, --fusion-card, --paths, --scene-cue-data: only with --method fused")

    report = evaluate_sequences(args.data, args.model, args.out, args.crops, args.seed,
                                panorama_every=args.panorama_every, method=args.method,
                                ray_address=args.ray)
    print(report["text"])
    return 0
