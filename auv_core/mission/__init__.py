"""Missions as the vehicle understands them, free of the wire (never imports pymavlink).

One module per idea, each imported from its own path (nothing is re-exported here):

* :mod:`auv_core.mission.items`: the typed items (:class:`~auv_core.mission.items.MissionItem`,
  ``Frame``, ``Command``), the MAVLink numbers and the two coordinate scales, written once,
  and the per-item validation;
* :mod:`auv_core.mission.path`: the geometry and time law of a path through waypoints;
* :mod:`auv_core.mission.planner`: :func:`~auv_core.mission.planner.plan_mission`, the one
  planner of the project (the controller, ``auv-ground mission show`` and the studies call it);
* :mod:`auv_core.mission.errors`: what can go wrong with a mission, a file or a plan;
* the file formats, one module each (:mod:`~auv_core.mission.toml_file`,
  :mod:`~auv_core.mission.plan_file`, :mod:`~auv_core.mission.wpl_file`), and
  :mod:`auv_core.mission.files`, which picks one by suffix and describes a mission.

The MAVLink messages that carry items, and the mission protocol, are in :mod:`auv_core.link`.
"""
