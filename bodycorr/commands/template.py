"""``bodycorr template``: write the rigged template as a mesh, a landmark file and a picture."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from data_schema.atomic import atomic_path

NAME = "template"
HELP = "write the rigged template (mesh, landmarks, picture) to a folder"
DESCRIPTION = """\
Write the rigged template that bodycorr fits to scans: DIR/template.ply (the mesh, each vertex
coloured by the bone that moves it most), DIR/landmarks.json (its 14 landmarks in meters, in the
landmark-file format that every bodycorr command reads) and DIR/template.png (front and side
views with the landmarks and the 17-bone skeleton). Without --template this is the default
template shipped with bodycorr (the MakeHuman CC0 body).

With --edge-length MM the template is first remeshed evenly (edges of about MM millimetres,
shorter where the body curves; skinning weights carried over, landmarks moved to the nearest new
vertex) and also written as DIR/template.template.npz, ready for --template of every command.
The default template has MakeHuman's uneven mesh (dense face and hands, 2 cm edges on the legs);
an even one covers a scan more uniformly, e.g. 16 mm gives ~8.4k vertices, fits faster and
lowers the shape distance on FAUST from ~3.1 to ~2.4 mm (benchmarks/RESULTS.md).

example:
  bodycorr template --out /tmp/template
  bodycorr template --out /tmp/mine --template my.template.npz
  bodycorr template --out /tmp/even --edge-length 16
  bodycorr fit scan.ply --landmarks scan.json --template /tmp/even/template.template.npz --out /tmp/fit
"""
ORDER = 90

log = logging.getLogger(__name__)


def add_arguments(parser) -> None:
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="output folder (created if needed)")
    parser.add_argument("--template", type=Path, default=None, metavar="PATH",
                        help="a *.template.npz written by bodycorr (default: the template shipped with bodycorr)")
    parser.add_argument("--edge-length", type=float, default=None, metavar="MM",
                        help="remesh the template evenly with edges of about MM millimetres (e.g. 16) and also "
                             "write DIR/template.template.npz")


def export_template(template, out: Path) -> dict[str, Path]:
    """Write ``template.ply``, ``landmarks.json`` and ``template.png`` into ``out``; returns the paths."""
    import trimesh

    from data_schema.landmark_io import write_landmarks

    from ..render import Panel, bone_colors, render_panels, rig_layers

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"mesh": out / "template.ply", "landmarks": out / "landmarks.json", "picture": out / "template.png"}

    colors = (bone_colors(template.weights.shape[1])[template.dominant_bone] * 255).round().astype(np.uint8)
    mesh = trimesh.Trimesh(template.vertices, template.faces, vertex_colors=colors, process=False)
    with atomic_path(paths["mesh"]) as tmp:
        mesh.export(tmp, file_type="ply")

    write_landmarks(paths["landmarks"], template.landmarks, "m", template=template.name,
                    vertex_ids={n: int(i) for n, i in zip(_names(), template.landmark_ids)})

    layers = rig_layers(template.vertices, template.faces, template.weights, template.joints, template.landmarks)
    see_through = rig_layers(template.vertices, template.faces, template.weights, template.joints,
                             template.landmarks, alpha=0.35)
    panels = [
        Panel(layers, title="front", view="front"),
        Panel(layers, title="subject's left side", view="left"),
        Panel(layers, title="back", view="back"),
        Panel(see_through, title="skeleton inside the body (see-through, 30 deg)", view=(10, 30)),
    ]
    render_panels(panels, paths["picture"], panel_size=(4, 6), dpi=110,
                  title=f"{template.name}: {len(template.vertices)} vertices, {len(template.faces)} faces, "
                        f"height {template.height:.3f} m; colour = dominant bone")
    return paths


def _names():
    from data_schema.landmarks import LANDMARK_NAMES

    return LANDMARK_NAMES


def run(args) -> int:
    from data_schema.errors import InputError
    from data_schema.template import load_template

    from ..assets import default_template

    if args.out.exists() and not args.out.is_dir():
        raise InputError("--out is an existing file, not a folder", path=args.out,
                         hint="give a folder (it is created if needed)")
    template = load_template(args.template) if args.template is not None else default_template()
    if args.edge_length is not None:
        from data_schema.template import save_template
        from fitting import remesh_template

        if not 1.0 <= args.edge_length <= 100.0:
            raise InputError(f"--edge-length {args.edge_length:g} mm is outside 1-100 mm",
                             hint="give millimetres, e.g. --edge-length 16")
        template = remesh_template(template, args.edge_length / 1000.0)
        args.out.mkdir(parents=True, exist_ok=True)
        npz = save_template(template, args.out / "template.template.npz")  # atomic itself
        log.info("wrote template: %s (%d vertices)", npz, len(template.vertices))
    paths = export_template(template, args.out)
    for kind, p in paths.items():
        log.info("wrote %s: %s", kind, p)
    return 0
