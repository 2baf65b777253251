"""Per-armature settings, ``Object.phasebetween``: style and its strength, tau, path curve, foot IK, floor height,
key mode."""
from __future__ import annotations

import zlib

import bpy

from .runtime_bridge import loaded_inbetweener, styles

AUTO = "AUTO"


def is_curve_object(_self, obj) -> bool:
    """Poll of the path picker: legacy curve objects (Bezier/NURBS/poly), not hair curves."""
    return obj.type == "CURVE"


def style_number(style: str) -> int:
    """A stable enum number per style id, so a saved choice survives a model with other styles."""
    return 0 if style == AUTO else 1 + zlib.crc32(style.encode()) % 2_000_000_000


def available_styles() -> tuple[str, ...]:
    """The runtime's style vocabulary, then any other style id of the loaded model.

    Never shrinks, so a saved choice stays readable; a style the loaded model
    does not know is refused when in-betweening, with a message.
    """
    model = loaded_inbetweener()
    extra = tuple(s for s in (model.styles if model is not None else ()) if s not in styles.STYLES)
    return tuple(styles.STYLES) + extra


_style_items_cache: dict = {"styles": None, "items": []}


def style_items(_self, _context):
    found = available_styles()
    if _style_items_cache["styles"] != found:  # Blender needs the strings kept alive
        items = [(AUTO, "Auto", "Let the model choose from the keyed poses", 0)]
        items += [(s, s.replace("-", " ").title(), f"Move in the '{s}' style", style_number(s)) for s in found]
        _style_items_cache.update(styles=found, items=items)
    return _style_items_cache["items"]


class PHASEBETWEEN_PG_settings(bpy.types.PropertyGroup):
    style: bpy.props.EnumProperty(name="Style", description="Motion style of the in-between", items=style_items)
    style_strength: bpy.props.FloatProperty(
        name="Strength",
        description="How much of the style is blended in: 0 gives Auto's motion, 1 the full style (ignored for Auto)",
        subtype="FACTOR", min=0.0, max=1.0, default=1.0,
    )
    tau: bpy.props.FloatProperty(
        name="Path Blend",
        description=("0: the model moves freely and the path curve is ignored; "
                     "1: the character's root follows the path curve"),
        subtype="FACTOR", min=0.0, max=1.0, default=0.5,
    )
    path: bpy.props.PointerProperty(
        name="Path",
        description=("Bezier or NURBS curve the root follows on the floor, stretched or squeezed along itself to run "
                     "from the first key's root to the second key's"),
        type=bpy.types.Object, poll=is_curve_object,
    )
    foot_ik: bpy.props.BoolProperty(
        name="Foot IK", description="Keep planted feet in place (leg IK from predicted contacts)", default=True,
    )
    use_floor_height: bpy.props.BoolProperty(
        name="Floor Height",
        description=("Stand the feet on a floor at this world height instead of the floor the keys stand on "
                     "(the lower foot at the keys)"),
        default=False,
    )
    floor_height: bpy.props.FloatProperty(
        name="Floor Height",
        description="World height (Z) of the floor the generated feet stand on, where the character's soles touch it",
        subtype="DISTANCE", unit="LENGTH", default=0.0,
    )
    key_mode: bpy.props.EnumProperty(
        name="Keys", description="How the generated motion is keyed",
        items=[("EVERY_FRAME", "Every Frame", "One key per frame on every written channel"),
               ("SPARSE", "Sparse", "Few Bezier keys per channel, within the tolerances, easier to edit")],
        default="EVERY_FRAME",
    )
    rotation_tolerance: bpy.props.FloatProperty(
        name="Rotation Tolerance", description="Sparse keys: largest rotation error of a joint at any frame (degrees)",
        min=0.01, max=10.0, default=0.5, precision=2,
    )
    location_tolerance: bpy.props.FloatProperty(
        name="Hips Tolerance", description="Sparse keys: largest error of the hips location at any frame",
        subtype="DISTANCE", unit="LENGTH", min=0.0001, max=0.1, default=0.002, precision=4,
    )
