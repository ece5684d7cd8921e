"""bodycorr transfer: carry colours, texture coordinates or feature points from the template to a scan."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy is imported when a command runs, not when the command line starts
    import numpy as np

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


def load_npy(path, what: str):
    """A numeric .npy array (no pickles); CorruptFileError for anything else."""
    import numpy as np

    from data_schema.errors import CorruptFileError, MissingFileError
    try:
        a = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise MissingFileError("file not found", path=path) from None
    except (OSError, ValueError, EOFError) as e:  # truncated, pickled, not an .npy at all
        raise CorruptFileError(f"not a numeric .npy array of {what} ({type(e).__name__}: {str(e)[:100]})",
                               path=path) from None
    if not isinstance(a, np.ndarray) or a.dtype.kind not in "biuf":
        raise CorruptFileError(f"holds no numeric array of {what}", path=path)
    return a


def _load_colors(spec: str, template) -> np.ndarray:
    import numpy as np

    from bodycorr.transfer import checker_colors
    from data_schema.errors import CorruptFileError, InputError, MissingFileError
    if spec == "checker":
        return checker_colors(template.vertices)
    if spec == "bones":
        from bodycorr.render import bone_colors
        return np.asarray(bone_colors(17))[template.dominant_bone]
    path = Path(spec)
    if not path.is_file():
        raise MissingFileError("file not found", path=path, hint="give a .npy or .ply, or 'checker' / 'bones'")
    if path.suffix not in (".npy", ".ply"):
        raise InputError("colours must be a .npy or a .ply", path=path)
    if path.suffix == ".npy":
        c = load_npy(path, "colours")
    else:
        import trimesh
        try:
            m = trimesh.load(path, process=False)
            c = np.asarray(m.visual.vertex_colors)[:, :3]
        except Exception as e:  # trimesh raises many types for broken files
            raise CorruptFileError(f"cannot be read as a PLY with vertex colours ({type(e).__name__})",
                                   path=path) from None
    try:
        c = np.asarray(c, float)
    except (TypeError, ValueError) as e:
        raise InputError(f"colours are not numbers ({e})", path=path) from None
    if c.ndim == 2 and not np.all(np.isfinite(c)):
        raise InputError("colours must be finite numbers", path=path)
    if c.ndim != 2 or c.shape[1] not in (3, 4):
        raise InputError(f"colours must be (n, 3) RGB, got shape {c.shape}", path=path)
    if len(c) != len(template.vertices):
        raise InputError(f"{len(c)} colours for a template of {len(template.vertices)} vertices", path=path,
                         hint="one colour per template vertex (pass the --template used for the fit)")
    c = c[:, :3]
    return c / 255.0 if c.max() > 1.0 else c


def run(args) -> int:
    import numpy as np

    from bodycorr.assets import default_template
    from bodycorr.transfer import read_feature_points, transfer_points, transfer_vertex_values
    from data_schema import load_scan, load_template
    from data_schema.atomic import atomic_path, write_json
    from data_schema.errors import InputError, MissingFileError
    from data_schema.result import read_result

    if not (args.colors or args.uv or args.feature_points):
        raise InputError("nothing to transfer", hint="give --colors, --uv and/or --feature-points")
    out = Path(args.dir)
    if not out.is_dir():
        raise MissingFileError("result folder not found", path=out)
    corr, report = read_result(out)
    template = load_template(args.template) if args.template else default_template()
    if len(template.vertices) != len(corr.fitted_vertices):
        raise InputError(f"the result has {len(corr.fitted_vertices)} template vertices, the template "
                         f"{len(template.vertices)}", path=out, hint="pass the --template used for the fit")
    scan_path = report.get("scan") or corr.meta.get("scan")
    if not isinstance(scan_path, str) or not scan_path:
        raise InputError("report.json does not name the scan", path=out, hint="re-run 'bodycorr correspond'")
    scan = load_scan(scan_path, units=corr.units)
    if scan.n_vertices != len(corr.scan_to_template_face):
        raise InputError("the scan file changed since the correspondence was computed", path=scan_path)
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
        uv = load_npy(args.uv, "texture coordinates")
        if uv.ndim != 2 or uv.shape[1] != 2 or len(uv) != len(template.vertices):
            raise InputError(f"texture coordinates must be ({len(template.vertices)}, 2), got {uv.shape}", path=args.uv)
        if not np.all(np.isfinite(uv)):
            raise InputError("texture coordinates must be finite numbers", path=args.uv)
        suv = transfer_vertex_values(corr, uv.astype(float))
        with atomic_path(out / "transfer_uv.npy") as tmp:
            np.save(tmp, suv)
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
