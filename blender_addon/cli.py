"""``sunlit addon build``: write the installable Blender extension zip."""

from __future__ import annotations


def register(sub, groups: dict) -> None:
    p = sub.add_parser("addon", help="the Blender add-on", description="Build the Blender extension.")
    s = p.add_subparsers(dest="addon_cmd", metavar="ACTION", required=True)
    b = s.add_parser("build", help="write the extension zip",
                     description="Write one zip that Blender installs with Edit > Preferences > Get Extensions > "
                                 "Install from Disk (or bpy.ops.extensions.package_install_files). It bundles the "
                                 "estimator core, the shipped ONNX model and wheels of onnxruntime and scikit-learn "
                                 "(with scipy, joblib, threadpoolctl), downloaded from PyPI.")
    b.add_argument("--out", required=True,
                   help="folder to write the zip into, or the zip's own path (ending in .zip)")
    b.add_argument("--python", nargs="+", default=["3.11", "3.13"],
                   help="Blender Python versions to bundle wheels for (default 3.11 3.13)")
    b.add_argument("--platform", nargs="+", default=["linux-x64"],
                   choices=["linux-x64", "windows-x64", "macos-arm64", "macos-x64"],
                   help="platforms to bundle wheels for (default linux-x64)")
    b.add_argument("--no-wheels", action="store_true",
                   help="bundle no wheels (for a Blender whose Python already has onnxruntime and scikit-learn)")
    b.set_defaults(func=cmd_build)


def cmd_build(args) -> int:
    from .build import build_extension

    path = build_extension(args.out, pythons=args.python, platforms=args.platform, wheels=not args.no_wheels)
    print(f"wrote {path}")
    return 0
