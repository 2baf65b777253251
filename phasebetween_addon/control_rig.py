"""Control rigs: armatures whose deform bones follow control bones through constraints.

A generated Rigify rig (``rig_id`` on the armature data, ``DEF-``/``ORG-``/``MCH-`` bones and a
``torso`` control) is animated through its controls; its deform bones carry no keys.  For such a rig

    rig_kind(obj) -> "rigify" | "auto_rig_pro" | None
    uses_control_path(obj, rig_map) -> bool     # in-between through the controls (raises for Auto-Rig Pro)
    deform_map(obj) -> rigs.RigMap              # canonical joint -> DEF- bone
    limb_modes(obj, fcurves, frames) -> {limb: LimbMode}   # IK/FK switch and pole toggle over a gap
    controls_for(modes) -> tuple[Control, ...]  # what to write and which deform bone each one places

Each :class:`Control` names the deform bone it is solved to place (``owner``) and how: ``"full"``
(location and rotation), ``"rotation"``, ``"location"``, ``"aim"`` (turned about its head to bring the owner's head
onto the target's), ``"twist"`` (turned about its own axis), or ``"swivel"`` (turn the knee/elbow plane about the
hip-ankle / shoulder-wrist line: by rotating an IK chain's root control about its own axis, or by moving
a pole control).  ``stage`` orders the solve: a control is solved after everything that moves its parent.
"""
from __future__ import annotations

import dataclasses

from .runtime_bridge import InputError, rigs

RIGIFY_REQUIRED = ("torso", "DEF-spine", "ORG-spine")
AUTO_RIG_PRO_MARKERS = ("c_root_master.x", "c_traj")
DRIVEN_PREFIXES = ("DEF-", "ORG-", "MCH-")
IK_FK_LIMIT = 1e-3
"""An IK_FK switch within this of 0 is pure IK, within this of 1 pure FK; in between both chains are solved."""

SIDES = ("L", "R")
LIMBS = tuple(f"{limb}.{s}" for limb in ("leg", "arm") for s in SIDES)
_SWITCH_BONE = {"leg": "thigh_parent", "arm": "upper_arm_parent"}


@dataclasses.dataclass(frozen=True)
class Control:
    name: str                 # control bone
    owner: str                # deform bone it places
    mode: str                 # "full" | "rotation" | "location" | "aim" | "twist" | "swivel"
    stage: int
    chain: tuple[str, str, str] = ()   # swivel: (root, middle, end) deform bones of the limb (their targets)
    measured: tuple[str, str, str] = ()   # swivel: the bones that show the IK chain's own pose (before tweaks)
    pole: bool = False        # swivel: move the control (a pole) instead of rotating it
    carried_by: str = ""      # owner is not a joint's bone: its target is this joint bone's, by the rest offset


@dataclasses.dataclass(frozen=True)
class LimbMode:
    ik: bool        # solve the IK controls
    fk: bool        # solve the FK controls
    pole: bool      # the IK chain aims at its pole control (Rigify's pole_vector)


def _bone_names(obj) -> set[str]:
    return {b.name for b in obj.data.bones}


def rig_kind(obj) -> str | None:
    """"rigify" for a generated Rigify rig, "auto_rig_pro" for an Auto-Rig Pro rig, else None."""
    if obj is None or obj.type != "ARMATURE":
        return None
    names = _bone_names(obj)
    if "rig_id" in obj.data.keys() and all(n in names for n in RIGIFY_REQUIRED):
        return "rigify"
    if any(n in names for n in AUTO_RIG_PRO_MARKERS):
        return "auto_rig_pro"
    return None


def _driven(bone: str | None) -> bool:
    return bool(bone) and bone.startswith(DRIVEN_PREFIXES)


def uses_control_path(obj, rig_map) -> bool:
    """True when the rig is a generated Rigify rig whose map plays the joints with driven (DEF/ORG/MCH) bones.

    An Auto-Rig Pro rig mapped to its deform bones is refused (InputError naming the rig type); mapped to
    its FK controls (preset ``auto_rig_pro_fk``) it is in-betweened like any FK rig.
    """
    kind = rig_kind(obj)
    hips = rig_map.bones.get("Hips") if rig_map is not None else None
    if kind == "rigify":
        return hips is None or _driven(hips) or rig_map.preset == "rigify"
    if kind == "auto_rig_pro" and rig_map is not None and rig_map.preset == "auto_rig_pro":
        raise InputError(
            f"Armature '{obj.name}' is an Auto-Rig Pro rig: its deform bones follow its controls (c_root_master.x, "
            "c_foot_ik.l ...), which PhaseBetween cannot solve yet. Switch the limbs to FK and pick the rig preset "
            "'Auto-Rig Pro (FK controls)' in the PhaseBetween panel (Rig), then in-between again.")
    return False


def deform_map(obj):
    """The generated Rigify rig's deform bones as a rig map (raises InputError naming missing ones)."""
    rig_map = rigs.map_with_preset("rigify", sorted(_bone_names(obj)))
    if rig_map.missing_required:
        raise InputError(f"Rigify rig '{obj.name}' has no deform bone for {', '.join(rig_map.missing_required)}: "
                         "generate it from the human meta-rig (Rigify > Generate Rig).")
    return rig_map


def switch_path(limb: str, prop: str) -> tuple[str, str]:
    """(bone, data path) of a limb's switch property (``IK_FK``, ``pole_vector``)."""
    kind, side = limb.split(".")
    bone = f"{_SWITCH_BONE[kind]}.{side}"
    return bone, f'pose.bones["{bone}"]["{prop}"]'


def _values(obj, fcurves, limb, prop, frames, default):
    bone, path = switch_path(limb, prop)
    pb = obj.pose.bones.get(bone)
    fc = fcurves.get((path, 0))
    if fc is not None:
        return [float(fc.evaluate(f)) for f in frames]
    return [float(pb[prop]) if pb is not None and prop in pb.keys() else default]


def limb_modes(obj, fcurves, frames) -> dict[str, LimbMode]:
    """Each limb's IK/FK switch and pole toggle over the gap's frames (their own F-curves, else their value)."""
    out = {}
    for limb in LIMBS:
        ik_fk = _values(obj, fcurves, limb, "IK_FK", frames, 0.0)
        pole = _values(obj, fcurves, limb, "pole_vector", frames, 0.0)
        out[limb] = LimbMode(ik=min(ik_fk) < 1.0 - IK_FK_LIMIT, fk=max(ik_fk) > IK_FK_LIMIT, pole=max(pole) > 0.5)
    return out


def _org(chain):
    return tuple("ORG-" + n.removeprefix("DEF-") for n in chain)


def _tweaks(upper: str, lower: str, s: str, stage: int) -> list[Control]:
    """An IK limb's knee/elbow and mid-segment tweak controls, moved onto the generated joints: Rigify's IK
    chains have IK stretch, so Blender's solver shortens a bent limb and leaves the middle joint short."""
    return [Control(f"{upper}_tweak.{s}.001", f"DEF-{upper}.{s}.001", "location", stage,
                    carried_by=f"DEF-{upper}.{s}"),
            Control(f"{lower}_tweak.{s}", f"DEF-{lower}.{s}", "location", stage),
            Control(f"{lower}_tweak.{s}.001", f"DEF-{lower}.{s}.001", "location", stage + 1,
                    carried_by=f"DEF-{lower}.{s}")]


def _leg(s: str, mode: LimbMode) -> list[Control]:
    chain = (f"DEF-thigh.{s}", f"DEF-shin.{s}", f"DEF-foot.{s}")
    out = []
    if mode.ik:
        swivel = f"thigh_ik_target.{s}" if mode.pole else f"thigh_ik.{s}"
        out += [Control(f"foot_ik.{s}", f"DEF-foot.{s}", "full", 2),
                Control(swivel, f"DEF-shin.{s}", "swivel", 3, chain, _org(chain), pole=mode.pole),
                Control(f"toe_ik.{s}", f"DEF-toe.{s}", "rotation", 3)]
        out += _tweaks("thigh", "shin", s, 4)
    if mode.fk:
        out += [Control(f"thigh_fk.{s}", f"DEF-thigh.{s}", "rotation", 2),
                Control(f"shin_fk.{s}", f"DEF-shin.{s}", "rotation", 3),
                Control(f"foot_fk.{s}", f"DEF-foot.{s}", "rotation", 4),
                Control(f"toe_fk.{s}", f"DEF-toe.{s}", "rotation", 5)]
    return out


def _arm(s: str, mode: LimbMode) -> list[Control]:
    chain = (f"DEF-upper_arm.{s}", f"DEF-forearm.{s}", f"DEF-hand.{s}")
    out = [Control(f"shoulder.{s}", f"DEF-shoulder.{s}", "rotation", 3)]
    if mode.ik:
        swivel = f"upper_arm_ik_target.{s}" if mode.pole else f"upper_arm_ik.{s}"
        out += [Control(f"hand_ik.{s}", f"DEF-hand.{s}", "full", 4),
                Control(swivel, f"DEF-forearm.{s}", "swivel", 5, chain, _org(chain), pole=mode.pole)]
        out += _tweaks("upper_arm", "forearm", s, 6)
    if mode.fk:
        out += [Control(f"upper_arm_fk.{s}", f"DEF-upper_arm.{s}", "rotation", 4),
                Control(f"forearm_fk.{s}", f"DEF-forearm.{s}", "rotation", 5),
                Control(f"hand_fk.{s}", f"DEF-hand.{s}", "rotation", 6)]
    return out


SPINE = (
    Control("torso", "DEF-spine.001", "full", 0),
    Control("spine_fk", "DEF-spine", "aim", 1),
    Control("spine_fk.002", "DEF-spine.003", "aim", 1),
    Control("tweak_spine", "DEF-spine", "twist", 2),
    Control("spine_fk.003", "DEF-spine.003", "rotation", 2),
    Control("neck", "DEF-spine.004", "rotation", 3),
    Control("head", "DEF-spine.006", "rotation", 4),
)
"""The torso places the spine's middle bone; the FK spine controls bend the hips and the chest onto theirs
and the hips tweak twists the hips (the hips and chest controls keep their own keys)."""


def controls_for(modes: dict[str, LimbMode]) -> tuple[Control, ...]:
    """The controls written for a gap with these limb modes, by stage."""
    out = list(SPINE)
    for s in SIDES:
        out += _leg(s, modes[f"leg.{s}"]) + _arm(s, modes[f"arm.{s}"])
    return tuple(sorted(out, key=lambda c: c.stage))


def all_controls() -> tuple[Control, ...]:
    """Every control any limb mode may write (their keys bound the gaps)."""
    both = LimbMode(ik=True, fk=True, pole=False)
    poles = LimbMode(ik=True, fk=False, pole=True)
    seen, out = set(), []
    for c in controls_for({limb: both for limb in LIMBS}) + controls_for({limb: poles for limb in LIMBS}):
        if c.name not in seen:
            seen.add(c.name)
            out.append(c)
    return tuple(out)


def check_controls(obj, controls) -> None:
    """Raise InputError naming controls the rig lacks (an older or customised Rigify rig)."""
    names = _bone_names(obj)
    absent = [c.name for c in controls if c.name not in names] + [
        c.owner for c in controls if c.owner not in names]
    if absent:
        raise InputError(f"Rigify rig '{obj.name}' has no bone {', '.join(sorted(set(absent)))}: regenerate it with "
                         "the current Rigify human meta-rig, or map its FK controls (rig preset 'Rigify (generated, "
                         "FK controls)') in the PhaseBetween panel (Rig).")
