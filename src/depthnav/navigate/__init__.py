"""`depthnav navigate`: closed-loop navigation, in families that import one way.

- :mod:`.geometry` (World, Layout, frames) and :mod:`.grid` (occupancy grid): what the others share;
- :mod:`.worlds` (registry: forest, sector, world files) and :mod:`.routing` (A*, carrot, route);
- :mod:`.knowledge` (PiPS, cost map) and :mod:`.local` (the planners, their critics, a registry);
- :mod:`.episode` (one episode), :mod:`.specs` (a run's episodes as data), :mod:`.models` (model
  files and their embodiment), :mod:`.runner` (episodes on an engine), :mod:`.results` and
  :mod:`.report` (the run directory), :mod:`.stage` (the command) and :mod:`.bench`.
"""
