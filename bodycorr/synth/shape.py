"""Body shapes from MakeHuman's macro modifiers (gender, age, muscle, weight, height, proportions).

The targets come from ``bodycorr/assets/macro_targets.npz`` (built by
``tools/build_synth_assets.py`` from MakeHuman's CC0 ``targets/macrodetails``), for the default
template's vertices and its 18 joints: a shaped body is ``rest + sum_t w_t delta_t``, joints
included, so the skeleton follows the shape the way MakeHuman moves its own rig (each joint is
the centre of a MakeHuman joint cube, and the targets move the cubes).

How MakeHuman blends the macro targets (the rule implemented by :func:`variable_weights` and
:meth:`ShapeModel.target_weights`; read off ``macro.json`` and the target file names)
---------------------------------------------------------------------------------------------
Every macro variable has a value in [0, 1] and is split into *parts*; each part names the
target label at its low and high end (``macro.json``). A value inside a part weighs the two end
labels linearly: ``t = (x - lo) / (hi - lo)``, ``w[low] = 1 - t``, ``w[high] = t``. The file's
part bounds carry small offsets so that a value belongs to one part only (``0.1874999``,
``0.49998``, ``1.01``...); the nominal bounds are those snapped to 1/16 (0, 0.1875, 0.5, 1).
An empty label means "no target" (the neutral middle of height and proportions). So:

* gender: female ``1 - x``, male ``x``;
* age: baby/child on [0, 0.1875], child/young on [0.1875, 0.5], young/old on [0.5, 1]
  (MakeHuman's ages: 1 year at 0, 11 at 0.1875, 25 at 0.5, 90 at 1);
* muscle, weight: min/average on [0, 0.5], average/max on [0.5, 1];
* height: minheight ``1 - 2x`` on [0, 0.5], maxheight ``2x - 1`` on [0.5, 1];
* proportions: uncommon ``1 - 2x`` on [0, 0.5], ideal ``2x - 1`` on [0.5, 1];
* race (african, asian, caucasian): three weights normalised to sum 1.

A target file names one label per variable of its *combination* (``macro.json``
``combinations``), e.g. ``height/female-young-maxmuscle-averageweight-maxheight`` belongs to
``genderagemuscleweightheight``. Its weight is the **product** of its labels' weights, so each
family of targets is a multilinear interpolation between the corners of the gender x age x
muscle x weight (x height or proportions) grid: ``{race}-{gender}-{age}`` (race x gender x age),
``universal-{gender}-{age}-{muscle}-{weight}``, ``height/...`` and ``proportions/...``.
All families are added to the base mesh.

The adult range used here is age 0.5-0.875 (25-74 years), where only the young and old corners
have weight (the asset keeps those only). Standing height is set by choosing the ``height``
modifier that gives a sampled stature (bisection; the stature is linear in it on each half).
"""
from __future__ import annotations

import functools
import json
import logging
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from data_schema.errors import MissingFileError, SchemaError

log = logging.getLogger(__name__)

MACRO_TARGETS_FILE = "macro_targets.npz"
ASSET_FORMAT = "bodycorr-macro-targets"
RACES = ("african", "asian", "caucasian")
#: MakeHuman's age value -> years: 1 y at 0, 25 y at 0.5, 90 y at 1 (piecewise linear).
AGE_MIN_YEARS, AGE_MID_YEARS, AGE_MAX_YEARS = 1.0, 25.0, 90.0
#: The adult range sampled (MakeHuman age values) and the stature range (meters).
ADULT_AGE = (0.5, 0.875)
HEIGHT_RANGE = (1.45, 2.05)
#: The sampled population (see :meth:`ShapeModel.sample`): the shares of bodies near female and near
#: male (the rest anywhere) and the gender values "near" covers; the Beta shapes of muscle and weight
#: and the range they are scaled to; the range of proportions; the share of statures drawn evenly
#: over the range; the normal stature (m) of gender 0 and its rise to gender 1, its sd (m); how far
#: (m) inside the stature range every draw stays.
FEMALE_SHARE, MALE_SHARE = 0.45, 0.45
NEAR_GENDER = 0.2
MUSCLE_BETA = (1.5, 1.5)
WEIGHT_BETA = (1.5, 1.3)
MACRO_RANGE = (0.02, 0.98)
PROPORTIONS_RANGE = (0.25, 1.0)
EVEN_STATURE_SHARE = 0.2
STATURE_FEMALE_M, STATURE_MALE_RISE_M, STATURE_SD_M = 1.63, 0.14, 0.08
STATURE_MARGIN_M = 0.02


def age_years(age: float) -> float:
    """MakeHuman's age value (0..1) in years."""
    if age < 0.5:
        return AGE_MIN_YEARS + (AGE_MID_YEARS - AGE_MIN_YEARS) * 2.0 * age
    return AGE_MID_YEARS + (AGE_MAX_YEARS - AGE_MID_YEARS) * 2.0 * (age - 0.5)


@dataclass(frozen=True)
class ShapeParams:
    """MakeHuman macro modifier values of one body (all in [0, 1]; 0.5 is MakeHuman's average).

    ``gender`` 0 female .. 1 male; ``age`` 0.5 = 25 years .. 1 = 90 years; ``muscle``, ``weight``
    0 min .. 1 max; ``height`` the height modifier (0 min .. 1 max); ``proportions`` 0 uncommon ..
    1 ideal; ``race`` (african, asian, caucasian) weights summing to 1.
    """

    gender: float = 0.5
    age: float = 0.5
    muscle: float = 0.5
    weight: float = 0.5
    height: float = 0.5
    proportions: float = 0.5
    race: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["race"] = {r: float(w) for r, w in zip(RACES, self.race)}
        d["age_years"] = round(age_years(self.age), 2)
        return {k: (round(float(v), 6) if isinstance(v, float) else v) for k, v in d.items()}


def _snap(x: float) -> float:
    return float(np.clip(np.round(x * 16.0) / 16.0, 0.0, 1.0))


def variable_weights(parts: list[dict], x: float) -> dict[str, float]:
    """Weights of a macro variable's labels at value ``x`` (MakeHuman's piecewise-linear rule).

    ``parts`` is the variable's ``parts`` list from ``macro.json``. Empty labels (no target) are
    left out of the result.
    """
    x = float(np.clip(x, 0.0, 1.0))
    for p in parts:
        lo, hi = _snap(p["lowest"]), _snap(p["highest"])
        if lo <= x <= hi and hi > lo:
            t = (x - lo) / (hi - lo)
            out: dict[str, float] = {}
            for label, w in ((p["low"], 1.0 - t), (p["high"], t)):
                if label:
                    out[label] = out.get(label, 0.0) + w
            return out
    raise ValueError(f"value {x} is in no part of {parts}")


class ShapeModel:
    """MakeHuman macro shape space on the default template (vertices and joints).

    Parameters
    ----------
    path : the asset file (default: ``bodycorr/assets/macro_targets.npz``).
    template : the template whose vertices the asset was built for (default template).
    """

    def __init__(self, path: str | Path | None = None, template=None):
        from bodycorr.assets import asset_path, default_template

        path = Path(path) if path else asset_path(MACRO_TARGETS_FILE)
        if not path.is_file():
            raise MissingFileError("macro-target asset not found", path=path,
                                   hint="rebuild it with 'python tools/build_synth_assets.py'")
        self.template = template if template is not None else default_template()
        with np.load(path, allow_pickle=False) as z:
            self.header = json.loads(str(z["header"]))
            coeffs = z["coeffs"].astype(np.float64)
            basis = z["basis_q"].astype(np.float64) * z["basis_scale"][:, None, None]
            src = z["source_vertex_ids"]
        if self.header.get("format") != ASSET_FORMAT:
            raise SchemaError("not a bodycorr macro-target asset", path=path)
        n = self.header["n_vertices"]
        tpl_src = self.template.source_vertex_ids
        if len(self.template.vertices) != n or tpl_src is None or not np.array_equal(tpl_src, src):
            raise SchemaError("the macro-target asset was built for another template", path=path,
                              hint="rebuild it with 'python tools/build_synth_assets.py' after the template")
        self.path = path
        self.n_vertices = n
        self.coeffs = coeffs                                   # (T, r)
        self.basis = basis.reshape(len(basis), -1)             # (r, 3 * P), coordinate-major
        self.rest = np.concatenate([self.template.vertices, self.template.joints])   # (P, 3)
        self.targets = list(self.header["targets"])
        self.labels = [tuple(lab) for lab in self.header["labels"]]
        self.families = [t.split(":", 1)[0] for t in self.targets]
        self.macro = self.header["macrotargets"]
        self.combinations = self.header["combinations"]
        self._y = basis[:, 1, :]                               # (r, P): heights need y only

    # -- weights ---------------------------------------------------------------------------
    def target_weights(self, params: ShapeParams) -> np.ndarray:
        """(T,) weight of every target for these macro values (product of the labels' weights)."""
        if not (ADULT_AGE[0] - 1e-9 <= params.age <= 1.0):
            raise ValueError(f"age {params.age} is outside the adult range kept in the asset (0.5..1)")
        race = np.asarray(params.race, dtype=float)
        race = race / race.sum()
        vw = {"race": dict(zip(RACES, race))}
        for var in ("gender", "age", "muscle", "weight", "height", "proportions"):
            vw[var] = variable_weights(self.macro[var]["parts"], getattr(params, var))
        w = np.zeros(len(self.targets))
        for k, (fam, labels) in enumerate(zip(self.families, self.labels)):
            prod = 1.0
            for var, label in zip(self.combinations[fam], labels):
                prod *= vw[var].get(label, 0.0)
                if prod == 0.0:
                    break
            w[k] = prod
        return w

    def points(self, params: ShapeParams) -> np.ndarray:
        """(P, 3) shaped template vertices followed by the 18 shaped joints, meters."""
        c = self.target_weights(params) @ self.coeffs
        delta = (c @ self.basis).reshape(3, -1).T
        return self.rest + delta

    def body(self, params: ShapeParams) -> tuple[np.ndarray, np.ndarray]:
        """Shaped rest vertices (n, 3) and joints (18, 3)."""
        p = self.points(params)
        return p[: self.n_vertices], p[self.n_vertices:]

    def standing_height(self, params: ShapeParams) -> float:
        """Extent along +y of the shaped rest body (meters)."""
        c = self.target_weights(params) @ self.coeffs
        y = self.rest[: self.n_vertices, 1] + (c @ self._y)[: self.n_vertices]
        return float(y.max() - y.min())

    def with_stature(self, params: ShapeParams, stature: float, tol: float = 2e-4) -> ShapeParams:
        """``params`` with the height modifier that gives standing height ``stature`` (meters).

        The height is monotonic in the modifier (MakeHuman's min/max height targets shrink or
        stretch the body); bisection on [0, 1]. Statures outside what the modifier reaches are
        clipped to its ends.
        """
        lo, hi = 0.0, 1.0
        h_lo = self.standing_height(replace(params, height=lo))
        h_hi = self.standing_height(replace(params, height=hi))
        if stature <= h_lo:
            return replace(params, height=lo)
        if stature >= h_hi:
            return replace(params, height=hi)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            h = self.standing_height(replace(params, height=mid))
            if abs(h - stature) < tol:
                break
            if h < stature:
                lo = mid
            else:
                hi = mid
        return replace(params, height=mid)

    # -- sampling --------------------------------------------------------------------------
    def sample(self, rng: np.random.Generator,
               height_range: tuple[float, float] = HEIGHT_RANGE) -> tuple[ShapeParams, float]:
        """A random adult: macro values and the stature they give (meters).

        Gender is bimodal (45% near female, 45% near male, 10% anywhere); age uniform over
        25-74 years; muscle Beta(1.5, 1.5) and weight Beta(1.5, 1.3) (slightly skewed to heavier)
        over [0.02, 0.98] (MakeHuman's extremes are moderate, so they are drawn often); proportions
        uniform on [0.25, 1]; race weights Dirichlet(1, 1, 1); stature: for 80% of bodies normal
        around 1.63 m (female) to 1.77 m (male), sd 8 cm, for 20% uniform over the whole range
        (so that 1.45-2.05 m is covered, not only its middle), always 2 cm inside ``height_range``.
        """
        u = rng.random()
        if u < FEMALE_SHARE:
            gender = rng.uniform(0.0, NEAR_GENDER)
        elif u < FEMALE_SHARE + MALE_SHARE:
            gender = rng.uniform(1.0 - NEAR_GENDER, 1.0)
        else:
            gender = rng.uniform(0.0, 1.0)
        age = rng.uniform(*ADULT_AGE)
        m_lo, m_span = MACRO_RANGE[0], MACRO_RANGE[1] - MACRO_RANGE[0]
        muscle = m_lo + m_span * rng.beta(*MUSCLE_BETA)
        weight = m_lo + m_span * rng.beta(*WEIGHT_BETA)
        proportions = rng.uniform(*PROPORTIONS_RANGE)
        race = tuple(float(r) for r in rng.dirichlet([1.0, 1.0, 1.0]))
        lo, hi = height_range[0] + STATURE_MARGIN_M, height_range[1] - STATURE_MARGIN_M
        if rng.random() < EVEN_STATURE_SHARE:   # spread evenly, so the tall and short ends are covered
            stature = float(rng.uniform(lo, hi))
        else:
            stature = float(np.clip(rng.normal(STATURE_FEMALE_M + STATURE_MALE_RISE_M * gender, STATURE_SD_M),
                                    lo, hi))
        p = ShapeParams(gender=float(gender), age=float(age), muscle=float(muscle), weight=float(weight),
                        height=0.5, proportions=float(proportions), race=race)
        p = self.with_stature(p, stature)
        return p, self.standing_height(p)


@functools.lru_cache(maxsize=2)
def default_shape_model() -> ShapeModel:
    """The shape model on the default template (read once)."""
    return ShapeModel()
