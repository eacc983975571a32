"""The ground-truth side: the grooved surface as an explicit CSG mesh, ray-traced in Mitsuba 3.

``reference.variant.select_variant()`` must run before anything imports mitsuba; the other
modules call it themselves.
"""
