"""PhaseBetween: neural in-betweening of armature keyframes (Blender 4.5 LTS / 5.0 extension).

Registration only; see registration.py. The work happens in pipeline.py.
"""
from __future__ import annotations


def register():
    from . import registration

    registration.register()


def unregister():
    from . import registration

    registration.unregister()
