"""The registry's techniques in the pipeline: which ones a command runs, what of a technique's facts
goes into a record (``groovebench.compare.record_fields``), how each technique's records are judged, and one case compared for several
techniques against one reference.

Judging. The absolute bounds of ``scenes/tolerances.py`` (``groovebench.compare.check_record``)
state what the paper's method must achieve: they are judged for ``METHOD_UNDER_TEST`` only. The
other techniques are peers being measured beside it, and each of them cannot represent some of
what the bounds ask by design (``NOT_REPRESENTED``): a bound for them would be a number chosen to
match their output today, which tests nothing. Their records are reported with every figure, on
the same judged pixels as the method's, with ``passed`` null ("not judged") and the reason in
``verdict_note``, so they never fail a run; a change in their figures is caught by their
baselines (``groovebench baselines update --technique NAME``), which judge each technique
against its own earlier figures.

Parameters. A command names each technique by a ``realtime.registry.TechniqueSpec`` (``--technique
normal_map:resolution=256``); a scene file's ``[technique.NAME]`` table gives the same technique
parameters of its own (``Scene.technique_params``), and the command's win where both give a key.
A technique is therefore built per scene (``prepare_techniques``). The record names it by the
spec's label (``normal_map[resolution=256]``; the bare name without command-line parameters, so
records and baseline keys from before parameters keep their names) and carries the parameters it
was built with in ``technique_params``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from groovebench.compare import check_record, compare_view, reference_frame
from realtime.registry import TechniqueSpec, base_name, check_values, create, known
from realtime.technique import PreparedScene
from scenes.errors import GroovebenchError
from scenes.loader import SceneError
from scenes.model import Camera, Light, Scene

#: The technique commands run unless told otherwise, and the one the scenes' bounds judge: the
#: paper's groove shader.
METHOD_UNDER_TEST = "grooves"
DEFAULT_TECHNIQUES = (METHOD_UNDER_TEST,)

#: Per peer technique, what it cannot represent by design (why the method's bounds do not apply).
NOT_REPRESENTED = {
    "normal_map": "not represented by design: a normal map shades the base point, so it has no parallax, "
                  "occlusion, silhouettes or cast shadows of the grooves (a peer technique: reported, not judged "
                  "against the paper's bounds)",
    "mesh": "the true geometry rasterised; its shadows come from a shadow map, whose errors lie within a texel "
            "of shadow edges (a peer technique: reported, not judged against the paper's bounds)",
    "pom": "not represented by design: parallax occlusion mapping intersects a height map of texel-centre samples, "
           "so vertical walls become slopes one texel wide, detail between texel centres is lost and there are no "
           "silhouettes (a peer technique: reported, not judged against the paper's bounds)",
    "relief": "not represented by design: relief mapping intersects the same height map as pom (walls become slopes "
              "one texel wide, detail between texel centres is lost, no silhouettes) and stops where its cone steps "
              "run out (a peer technique: reported, not judged against the paper's bounds)",
    "plain": "not represented by design: the plain shader draws no grooves at all, it is the denominator of the "
             "overhead ratio (a peer technique: reported, not judged against the paper's bounds)",
}
#: The note of a registered peer not listed in ``NOT_REPRESENTED``.
PEER_NOTE = "a peer technique: reported, not judged against the paper's bounds (they state what the paper's " \
            "method must achieve)"


def specs(techniques) -> tuple[TechniqueSpec, ...]:
    """``techniques`` as specs: each a ``TechniqueSpec`` or a bare registered name."""
    return tuple(t if isinstance(t, TechniqueSpec) else TechniqueSpec(t) for t in techniques)


def scene_parameters(scene: Scene, spec: TechniqueSpec) -> dict:
    """The parameters ``spec``'s technique is built with for ``scene``: the scene file's
    ``[technique.NAME]`` table, overridden key by key by the spec's. A key of the file's table the
    technique does not take, or a value not of its type (``realtime.registry.check_values``), is
    the file's error: ``SceneError`` ``FILE: technique.NAME.KEY: ...``; so is a value the
    technique's constructor refuses (out of range), and a table whose NAME is not registered
    (``FILE: technique.NAME: ...``, listing the known ones)."""
    for name in scene.technique_params:
        if name not in known():
            raise SceneError(scene.source, f"technique.{name}", f"unknown technique; known: {', '.join(known())}")
    from_file = dict(scene.technique_params.get(spec.name, {}))
    for key, value in from_file.items():
        try:
            check_values(spec.name, {key: value})
            create(spec.name, **{key: value})
        except GroovebenchError as exc:
            raise SceneError(scene.source, f"technique.{spec.name}.{key}", str(exc)) from None
    try:
        create(spec.name, **from_file)  # the parameters together (min_steps <= max_steps)
    except GroovebenchError as exc:
        raise SceneError(scene.source, f"technique.{spec.name}", str(exc)) from None
    return {**from_file, **spec.kwargs}


def prepare_techniques(scene: Scene, techniques) -> dict[str, PreparedScene]:
    """``{label: PreparedScene}``: each of ``techniques`` (``specs``) built with its parameters for
    ``scene`` (``scene_parameters``) and prepared, in order. A spec with parameters names its
    facts by its label, so records, baseline keys and image folders tell it from the bare one."""
    prepared = {}
    for spec in specs(techniques):
        params = scene_parameters(scene, spec)
        ready = create(spec.name, **params).prepare(scene)
        facts = ready.technique_facts
        # what it was built with is a fact of the record (compare.record_fields)
        ready.technique_facts = replace(facts, name=spec.label, extras={**facts.extras, "technique_params": params})
        prepared[spec.label] = ready
    return prepared


def check_techniques_for(scenes, techniques) -> None:
    """Build (not prepare) each of ``techniques`` with its parameters, and with each scene's
    (``scene_parameters``), so that a key it does not take or a value it refuses is an input error
    before anything runs (building is cheap: the bake and upload are ``prepare``'s)."""
    for spec in specs(techniques):
        create(spec.name, **spec.kwargs)
        for scene in scenes:
            create(spec.name, **scene_parameters(scene, spec))


def verdict(scene: Scene, record: dict) -> None:
    """Fill ``failures``, ``passed`` and ``verdict_note`` of ``record``: the scene's bounds for the
    method under test (passed True/False), not judged for a peer (passed None, note says why)."""
    if record.get("judged_pixels") == 0:
        # nothing was measured: compare_view's failure says why, for every technique alike
        record["passed"] = False
        record["verdict_note"] = None
    elif base_name(record.get("technique", METHOD_UNDER_TEST)) == METHOD_UNDER_TEST:
        record["failures"] = check_record(scene, record)
        record["passed"] = not record["failures"]
        record["verdict_note"] = None
    else:
        record["failures"] = []
        record["passed"] = None
        record["verdict_note"] = NOT_REPRESENTED.get(base_name(record["technique"]), PEER_NOTE)


def compare_techniques(scene: Scene, prepared: dict[str, PreparedScene], view: Camera, light: Light,
                       settings, out_dir: Path) -> list[dict]:
    """One case (view, light, mode) for every prepared technique (``{name: PreparedScene}``), each
    judged (``verdict``): the reference is rendered once and shared, and every technique is judged
    on the same pixels (the judged mask is the scene's, ``groovebench.compare``)."""
    sized = settings.sized(scene)
    reference = reference_frame(sized, sized.view(view.name), sized.light(light.name), settings)
    records = []
    for ready in prepared.values():
        record = compare_view(scene, ready, view, light, settings, out_dir, reference=reference)
        verdict(scene, record)
        records.append(record)
    return records
