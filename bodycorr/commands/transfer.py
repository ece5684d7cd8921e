"""bodycorr transfer: carry colours, texture coordinates or feature points from the template to a scan."""
from __future__ import annotations

from pathlib import Path

NAME = "transfer"
ORDER = 15
HELP = "carry per-vertex colours, texture coordinates or feature points from the template to the scan"
DESCRIPTION = """\
Uses the correspondence in DIR (written by 'bodycorr correspond' or 'fit') to carry data from the
template to the scan, like the paper's Figure 5:

  --colors FILE      per-template-vertex RGB: a .npy (n, 3) in [0, 1] or 0-255, or a PLY of the template
                     topology with vertex colours; or the built-in patterns 'checker' (a 3-D checkerboard
                     that shows stretching) and 'bones' (dominant skinning bone)
  --uv FILE          per-template-vertex texture coordinates, .npy (n, 2)
  --feature-points FILE   JSON {"vertex_ids": {name: id}} or {"points": {name: [x, y, z]}} on the template

Writes DIR/transfer_colors.ply (the scan with colours), DIR/transfer_uv.npy (scan vertex UVs),
DIR/feature_points.json (points in the scan's units) and DIR/transfer.png (template and scan side by side).

example:
  bodycorr correspond scan.ply --out result && bodycorr transfer result --colors checker
"""


def add_arguments(p) -> None:
    p.add_argument("dir", help="a result folder of 'bodycorr correspond' or 'bodycorr fit'")
    p.add_argument("--colors", metavar="FILE|checker|bones", help="per-template-vertex colours to carry")
    p.add_argument("--uv", metavar="FILE.npy", help="per-template-vertex texture coordinates (n, 2)")
    p.add_argument("--feature-points", metavar="FILE.json", help="feature points on the template")
    p.add_argument("--template", metavar="PATH", help="the template used for the fit (default: bundled)")
    p.add_argument("--no-picture", action="store_true", help="do not render transfer.png")


def _load_colors(spec: str, template) -> "np.ndarray":
    import numpy as np

    from bodycorr.transfer import checker_colors
    from data_schema.errors import InputError, MissingFileError
    if spec == "checker":
        return checker_colors(template.vertices)
    if spec == "bones":
        from bodycorr.render import bone_colors
        return np.asarray(bone_colors(17))[template.dominant_bone]
    path = Path(spec)
    if not path.is_file():
        raise MissingFileError("file not found", path=path, hint="give a .npy or .ply, or 'checker' / 'bones'")
    if path.suffix == ".npy":
        c = np.load(path, allow_pickle=False)
    elif path.suffix == ".ply":
        import trimesh
        m = trimesh.load(path, process=False)
        c = np.asarray(m.visual.vertex_colors)[:, :3]
    else:
        raise InputError("colours must be a .npy or a .ply", path=path)
    c = np.asarray(c, float)
    if c.ndim != 2 or c.shape[1] not in (3, 4):
        raise InputError(f"colours must be (n, 3) RGB, got shape {c.shape}", path=path)
    c = c[:, :3]
    return c / 255.0 if c.max() > 1.0 else c


def run(args) -> int:
    import numpy as np

    from bodycorr.assets import default_template
    from bodycorr.transfer import read_feature_points, transfer_points, transfer_vertex_values
    from data_schema import load_scan, load_template
    from data_schema.atomic import atomic_path, write_json
    from data_schema.errors import InputError
    from data_schema.result import read_result

    if not (args.colors or args.uv or args.feature_points):
        raise InputError("nothing to transfer", hint="give --colors, --uv and/or --feature-points")
    out = Path(args.dir)
    corr, report = read_result(out)
    template = load_template(args.template) if args.template else default_template()
    if len(template.vertices) != len(corr.fitted_vertices):
        raise InputError(f"the result has {len(corr.fitted_vertices)} template vertices, the template "
                         f"{len(template.vertices)}", path=out, hint="pass the --template used for the fit")
    scan = load_scan(report["scan"], units=corr.units)
    if scan.n_vertices != len(corr.scan_to_template_face):
        raise InputError("the scan file changed since the correspondence was computed", path=report["scan"])
    picture_layers = []
    if args.colors:
        tc = _load_colors(args.colors, template)
        sc = np.clip(transfer_vertex_values(corr, tc), 0, 1)
        import trimesh
        m = trimesh.Trimesh(scan.to_file_units(scan.vertices), scan.faces, process=False,
                            vertex_colors=(255 * sc).astype(np.uint8))
        with atomic_path(out / "transfer_colors.ply") as tmp:
            m.export(tmp)
        picture_layers.append(("colours", tc, sc))
        print(f"wrote {out / 'transfer_colors.ply'}") if not args.quiet else None
    if args.uv:
        uv = np.load(args.uv, allow_pickle=False)
        if uv.ndim != 2 or uv.shape[1] != 2:
            raise InputError(f"texture coordinates must be (n, 2), got {uv.shape}", path=args.uv)
        suv = transfer_vertex_values(corr, uv)
        np.save(out / "transfer_uv.npy", suv)
        print(f"wrote {out / 'transfer_uv.npy'}") if not args.quiet else None
    feature = None
    if args.feature_points:
        names, ids = read_feature_points(Path(args.feature_points), template)
        pts = transfer_points(corr, ids)
        doc = {"units": corr.units, "points": {n: [float(x) for x in p] for n, p in zip(names, pts)},
               "template_vertex_ids": {n: int(i) for n, i in zip(names, ids)}}
        write_json(out / "feature_points.json", doc)
        feature = (template.vertices[ids], pts * scan.scale)
        print(f"wrote {out / 'feature_points.json'}") if not args.quiet else None
    if not args.no_picture:
        _picture(out / "transfer.png", template, scan, picture_layers, feature, corr)
    return 0


def _picture(path, template, scan, color_layers, feature, corr):
    import numpy as np

    from bodycorr.render import MeshLayer, Panel, PointLayer, frame_from_landmarks, render_panels

    up, front = frame_from_landmarks(corr.fitted_vertices[template.landmark_ids] * scan.scale)
    tc, sc = (color_layers[0][1], color_layers[0][2]) if color_layers else ((0.8, 0.8, 0.8), (0.8, 0.8, 0.8))
    tl = [MeshLayer(template.vertices, template.faces, tc)]
    sl = [MeshLayer(scan.vertices, scan.faces, sc)]
    if feature is not None:
        k = len(feature[0])
        cols = np.random.default_rng(0).random((k, 3)) * 0.8 + 0.1
        tl.append(PointLayer(feature[0], color=cols, size=30))
        sl.append(PointLayer(feature[1], color=cols, size=30))
    render_panels([Panel(tuple(tl), title="template"), Panel(tuple(sl), title="scan", up=up, front=front)], path,
                  title="transfer through the correspondence")
