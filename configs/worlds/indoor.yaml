# An office floor of 12 x 10 m: a corridor along x (y 4.2 to 5.8 m) with three rooms to its north
# and three to its south, each entered by a 1.2 m door; two more (1.1 m) join neighbouring rooms
# (office A to the meeting room, the kitchen to the store). Drive it with
#   depthnav navigate --world configs/worlds/indoor.yaml
# Format: src/depthnav/navigate/worlds/world_file.py; object kinds: depthnav.objects.from_spec.
#
#        x=0             4               8              12
#   y=10 +---------------+---------------+---------------+
#        | office A      | meeting       | office B      |
#        |                 room          |               |
#        |               |               |               |
#   5.8  +----------   --+------   ------+----   --------+
#        | corridor                                      |
#   4.2  +------   ----------+-----   -----+-------   ---+
#        | open office       | kitchen     | store       |
#        |                   |             |             |
#        |                   |                           |
#   y=0  +-------------------+-------------+-------------+
#        x=0                 5             8.5           12
#
# Furniture, all kinds of the object library (the robot is 0.48 m tall, checked radius 0.198 m):
# - desks: kind table, 0.75 m high (the top's underside at 0.71 m): the robot passes under the
#   top and must keep off the legs in its corners;
# - chairs: kind table, 0.45 m high with a 0.04 m seat (0.41 to 0.45 m): below the robot's top,
#   so it cannot pass under them;
# - cabinets, shelves, counters, a fridge and a printer: kind box; a parcel on the floor: kind low;
# - bins and planters: kinds can (the training set's trash can) and cylinder; a column: cylinder;
# - a floor lamp and a coat stand: kind pole.
# The map the robot knows holds the walls only; the furniture it sees with its camera.
name: indoor
bounds: {x: [0, 12], y: [0, 10]}
wall_thickness: 0.1
wall_height: 2.0
walls:
  # the corridor's north side: doors to office A (x 2.45-3.65), the meeting room (5.4-6.6), office B (8.9-10.1)
  - {x0: 0, y0: 5.8, x1: 2.45, y1: 5.8}
  - {x0: 3.65, y0: 5.8, x1: 5.4, y1: 5.8}
  - {x0: 6.6, y0: 5.8, x1: 8.9, y1: 5.8}
  - {x0: 10.1, y0: 5.8, x1: 12, y1: 5.8}
  # the corridor's south side: doors to the open office (x 1.45-2.65), the kitchen (6.1-7.3), the store (10.1-11.3)
  - {x0: 0, y0: 4.2, x1: 1.45, y1: 4.2}
  - {x0: 2.65, y0: 4.2, x1: 6.1, y1: 4.2}
  - {x0: 7.3, y0: 4.2, x1: 10.1, y1: 4.2}
  - {x0: 11.3, y0: 4.2, x1: 12, y1: 4.2}
  # office A | meeting room, with a door at y 8.35-9.45; meeting room | office B
  - {x0: 4, y0: 5.8, x1: 4, y1: 8.35}
  - {x0: 4, y0: 9.45, x1: 4, y1: 10}
  - {x0: 8, y0: 5.8, x1: 8, y1: 10}
  # open office | kitchen; kitchen | store, with a door at y 0.75-1.85
  - {x0: 5, y0: 0, x1: 5, y1: 4.2}
  - {x0: 8.5, y0: 0, x1: 8.5, y1: 0.75}
  - {x0: 8.5, y0: 1.85, x1: 8.5, y1: 4.2}
objects:
  # office A (x 0-4, y 5.8-10)
  - {kind: table, x: 0.55, y: 7.6, length: 1.4, width: 0.7, height: 0.75, yaw: 1.5708}   # desk on the west wall
  - {kind: table, x: 1.25, y: 7.6, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}   # its chair
  - {kind: table, x: 2.2, y: 8.6, length: 1.4, width: 0.7, height: 0.75}                 # island desk
  - {kind: table, x: 2.2, y: 9.3, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}    # its chair
  - {kind: box, x: 0.35, y: 9.5, length: 0.5, width: 0.6, height: 1.3}                    # filing cabinet
  - {kind: box, x: 3.0, y: 9.72, length: 1.0, width: 0.4, height: 1.8}                    # bookshelf
  - {kind: cylinder, x: 0.4, y: 6.3, radius: 0.15, height: 0.4}                           # waste bin
  # meeting room (x 4-8, y 5.8-10)
  - {kind: table, x: 6.2, y: 8.1, length: 2.0, width: 1.0, height: 0.74, leg: 0.06}       # conference table
  - {kind: table, x: 5.7, y: 7.15, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}   # chairs around it
  - {kind: table, x: 6.8, y: 7.15, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}
  - {kind: table, x: 5.7, y: 9.05, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}
  - {kind: table, x: 6.8, y: 9.05, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}
  - {kind: table, x: 7.65, y: 8.1, length: 0.45, width: 0.45, height: 0.45, leg: 0.04, yaw: 1.5708}
  - {kind: box, x: 7.7, y: 6.6, length: 0.4, width: 1.2, height: 0.8}                     # sideboard
  - {kind: pole, x: 4.4, y: 6.2, radius: 0.03, height: 1.6}                               # floor lamp
  - {kind: can, x: 7.6, y: 9.6}                                                           # trash can
  # office B (x 8-12, y 5.8-10): two desks back to back
  - {kind: table, x: 10.0, y: 8.0, length: 1.4, width: 0.7, height: 0.75}
  - {kind: table, x: 10.0, y: 8.8, length: 1.4, width: 0.7, height: 0.75}
  - {kind: table, x: 10.0, y: 7.2, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}    # their chairs
  - {kind: table, x: 10.0, y: 9.6, length: 0.45, width: 0.45, height: 0.45, leg: 0.04, yaw: 3.1416}
  - {kind: box, x: 8.35, y: 9.3, length: 0.5, width: 0.6, height: 1.3}                    # filing cabinets
  - {kind: box, x: 8.35, y: 8.6, length: 0.5, width: 0.6, height: 1.3}
  - {kind: cylinder, x: 11.6, y: 6.2, radius: 0.15, height: 0.4}                          # waste bin
  - {kind: cylinder, x: 11.6, y: 9.6, radius: 0.25, height: 0.6}                          # planter
  # corridor (y 4.2-5.8)
  - {kind: can, x: 0.4, y: 5.0}                                                           # trash can at its end
  - {kind: cylinder, x: 8.3, y: 5.45, radius: 0.15, height: 1.1}                          # water cooler
  - {kind: pole, x: 11.6, y: 5.0, radius: 0.03, height: 1.8}                              # coat stand
  # open office (x 0-5, y 0-4.2): two rows of desks either side of an aisle below the door, chairs
  # on their north side
  - {kind: table, x: 0.85, y: 0.85, length: 1.4, width: 0.7, height: 0.75}
  - {kind: table, x: 3.25, y: 0.85, length: 1.4, width: 0.7, height: 0.75}
  - {kind: table, x: 0.85, y: 2.95, length: 1.4, width: 0.7, height: 0.75}
  - {kind: table, x: 3.25, y: 2.95, length: 1.4, width: 0.7, height: 0.75}
  - {kind: table, x: 0.85, y: 1.6, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}
  - {kind: table, x: 3.25, y: 1.6, length: 0.45, width: 0.45, height: 0.45, leg: 0.04, yaw: 0.3}
  - {kind: table, x: 0.85, y: 3.7, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}
  - {kind: table, x: 3.4, y: 3.7, length: 0.45, width: 0.45, height: 0.45, leg: 0.04, yaw: -0.4}
  - {kind: box, x: 4.6, y: 0.3, length: 0.6, width: 0.5, height: 1.0}                     # cabinet
  - {kind: cylinder, x: 4.65, y: 3.8, radius: 0.15, height: 0.4}                          # waste bin
  - {kind: pole, x: 0.3, y: 3.9, radius: 0.025, height: 1.7}                              # floor lamp
  # kitchen (x 5-8.5, y 0-4.2)
  - {kind: box, x: 6.5, y: 0.35, length: 2.4, width: 0.6, height: 0.9}                    # counter
  - {kind: box, x: 5.45, y: 3.75, length: 0.7, width: 0.7, height: 1.8}                   # fridge
  - {kind: table, x: 5.9, y: 2.0, length: 0.8, width: 0.8, height: 0.74}                  # cafe table
  - {kind: table, x: 5.9, y: 1.25, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}   # its chairs
  - {kind: table, x: 5.9, y: 2.75, length: 0.45, width: 0.45, height: 0.45, leg: 0.04}
  - {kind: can, x: 8.15, y: 3.8}                                                          # trash can
  - {kind: cylinder, x: 7.55, y: 3.85, radius: 0.2, height: 0.7}                          # recycling bin
  # store (x 8.5-12, y 0-4.2)
  - {kind: box, x: 11.7, y: 1.2, length: 0.4, width: 1.8, height: 2.0}                    # shelving
  - {kind: box, x: 9.3, y: 3.75, length: 0.8, width: 0.6, height: 1.0}                    # printer
  - {kind: box, x: 9.0, y: 0.4, length: 0.6, width: 0.5, height: 0.6}                     # stacked boxes
  - {kind: low, x: 11.0, y: 0.4, length: 0.5, width: 0.4, height: 0.1}                    # a parcel on the floor
  - {kind: cylinder, x: 10.2, y: 2.3, radius: 0.15, height: 2.0}                          # column
  - {kind: cylinder, x: 8.85, y: 2.9, radius: 0.15, height: 0.4}                          # waste bin
# Episodes: start (x, y, heading) and goal (x, y), each between two rooms; a start faces along
# the first leg of its global path on the walls-only map, as a sector world's does.
episodes:
  - {start: [1.8, 6.6, -0.41], goal: [10.5, 1.2]}  # office A -> store
  - {start: [4.2, 2.0, 2.36], goal: [11.3, 8.0]}   # open office -> office B
  - {start: [6.0, 6.3, -1.31], goal: [6.7, 1.2]}   # meeting room -> kitchen
  - {start: [6.7, 3.4, 1.77], goal: [3.3, 8.0]}    # kitchen -> office A
  - {start: [9.5, 6.5, -1.79], goal: [2.05, 1.0]}  # office B -> open office
  - {start: [0.9, 5.0, 0.04], goal: [11.3, 8.0]}   # corridor -> office B
  - {start: [9.8, 3.0, 0.93], goal: [4.6, 7.5]}    # store -> meeting room
  - {start: [3.3, 8.0, 1.12], goal: [6.0, 9.6]}    # office A -> meeting room (side door)
  - {start: [6.0, 9.6, -2.78], goal: [4.2, 2.0]}   # meeting room -> open office
  - {start: [6.7, 1.2, 0.0], goal: [10.5, 1.2]}    # kitchen -> store (side door)
  - {start: [10.5, 1.2, 3.04], goal: [1.8, 6.6]}   # store -> office A
  - {start: [11.3, 8.0, -2.26], goal: [6.7, 3.4]}  # office B -> kitchen
  - {start: [2.05, 1.0, 1.52], goal: [6.0, 6.3]}   # open office -> meeting room
  - {start: [11.0, 5.0, -3.1], goal: [2.05, 1.0]}  # corridor -> open office
  - {start: [4.6, 7.5, -0.88], goal: [9.5, 6.5]}   # meeting room -> office B
  - {start: [2.05, 2.2, 1.49], goal: [9.8, 3.0]}   # open office -> store
  - {start: [3.3, 9.0, -0.26], goal: [6.7, 3.4]}   # office A -> kitchen
  - {start: [10.8, 3.4, 1.85], goal: [3.3, 8.0]}   # store -> office A
  - {start: [9.0, 7.3, -1.34], goal: [0.9, 5.0]}   # office B -> corridor
  - {start: [7.8, 2.8, 2.24], goal: [9.5, 6.5]}    # kitchen -> office B
  - {start: [6.0, 6.3, -1.3], goal: [10.8, 3.4]}   # meeting room -> store
  - {start: [2.05, 2.2, 1.49], goal: [3.3, 9.0]}   # open office -> office A
