"""Navigation: from a frame's local map and the target marker to wheel speeds.

The downstream stage of the paper (Sec 3 and 5). ``target`` finds the marker, ``policy`` decides:
the paper's Table 1 (``table1``) with an obstacle and target memory (``memory``) and a committed
detour (``detour``); ``control`` turns a decision into wheel speeds (eq 21-22), ``kinematics``
integrates them (eq 19, corrected), and ``replay`` runs all of it over a recorded sequence
(``lasercal navigate``). The planners the policy is compared with: ``reference``, the dynamic
window approach alone, and ``dwa``, the same DWA under a global planner (``global_planner``:
Dijkstra on the inflated remembered map) with recovery, as ROS's move_base runs it.
"""
