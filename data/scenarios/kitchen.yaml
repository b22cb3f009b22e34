# A third room of our own design (issue #24): a shared kitchen corner, not a room of the paper.
#
# Two people (a host who is there from the start and a guest who comes in through the doorway behind the
# viewer's right) and four objects (a kettle close by on the left counter, the fridge further left, a
# radio on the shelf to the right, the window behind the right shoulder), so 6 entities against the
# paper's 9 and 9, and 16 feature columns against their 24. Its gaze classes are its own: 5 of them, a
# wide centre and two wide sides (the paper's rooms have 6 and 7 narrower ones). Its study is simulated
# like the paper's two (params.yaml `simulate`); it is a room for the transfer and pooled fits, with no
# per-room cross-validation of the paper's networks (params.yaml `studies`).
#
# Angles: signed degrees in the viewer's frame, 0 = straight ahead, + = to the viewer's right.
#
# Feature columns (the model input, in this order; all floats, 0/1 for on/off):
#   P_present, P_azimuth (azimuth / 90, clipped), P_action (action code / 6), P_talking, P_pointed_at
#                    for P = host, guest
#   kettle_boil      1 while the kettle boils (a rising hiss)   kettle_click   1 while it clicks off
#   fridge_door      1 while the fridge door is open (its light and hum)
#   radio            1 while the radio plays                    window_car     1 while a car passes outside
#   window_pointed   1 while someone points at the window
name: kitchen
description: 'a shared kitchen corner: a host, a guest who comes in, a kettle, the fridge, a radio and the window'
duration_s: 150.0
step_s: 0.1
near_m: 1.6
class_edges_deg: [-100, -45, -15, 15, 45, 100]
entities:
  - {id: host, kind: person, label: host, azimuth_deg: 15.0, distance_m: 1.4, present: true}
  - {id: guest, kind: person, label: guest, azimuth_deg: 110.0, distance_m: 3.0, present: false}
  - {id: kettle, kind: object, label: kettle on the counter, azimuth_deg: -30.0, distance_m: 1.0, stimuli: {boil: [sound], click: [sound]}}
  - {id: fridge, kind: object, label: fridge, azimuth_deg: -75.0, distance_m: 2.2, stimuli: {open: [visual, sound]}}
  - {id: radio, kind: object, label: radio on the shelf, azimuth_deg: 40.0, distance_m: 2.0, stimuli: {play: [sound]}}
  - {id: window, kind: object, label: window, azimuth_deg: 95.0, distance_m: 2.5, stimuli: {car: [visual, sound]}}
events:
  - {t: 1.0, entity: host, stimulus: speak, duration_s: 3.0}
  - {t: 5.0, entity: kettle, stimulus: boil, duration_s: 6.0}
  - {t: 7.5, entity: host, stimulus: walk, duration_s: 2.0, to_deg: -10.0}
  - {t: 11.0, entity: kettle, stimulus: click, duration_s: 0.8}
  - {t: 13.0, entity: radio, stimulus: play, duration_s: 9.0}
  - {t: 15.0, entity: guest, stimulus: enter, duration_s: 3.0, from_deg: 110.0, to_deg: 55.0}
  - {t: 18.5, entity: guest, stimulus: wave, duration_s: 2.0}
  - {t: 19.0, entity: host, stimulus: speak, duration_s: 2.5}
  - {t: 22.5, entity: guest, stimulus: converse, duration_s: 8.0, with: [host], turn_s: 2.0}
  - {t: 31.5, entity: window, stimulus: car, duration_s: 2.5}
  - {t: 34.0, entity: guest, stimulus: point, duration_s: 2.0, target: window}
  - {t: 37.0, entity: host, stimulus: walk, duration_s: 2.5, to_deg: -55.0}
  - {t: 40.0, entity: fridge, stimulus: open, duration_s: 4.0}
  - {t: 44.5, entity: host, stimulus: speak, duration_s: 3.0}
  - {t: 48.0, entity: host, stimulus: walk, duration_s: 2.5, to_deg: 5.0}
  - {t: 51.0, entity: guest, stimulus: arms_crossed, duration_s: 6.0}
  - {t: 52.0, entity: kettle, stimulus: boil, duration_s: 5.0}
  - {t: 57.0, entity: kettle, stimulus: click, duration_s: 0.8}
  - {t: 58.5, entity: host, stimulus: point, duration_s: 2.0, target: guest}
  - {t: 59.0, entity: guest, stimulus: speak, duration_s: 3.0}
  - {t: 63.0, entity: radio, stimulus: play, duration_s: 7.0}
  - {t: 65.0, entity: guest, stimulus: walk, duration_s: 3.0, to_deg: -20.0}
  - {t: 69.0, entity: window, stimulus: car, duration_s: 2.0}
  - {t: 72.0, entity: host, stimulus: converse, duration_s: 7.0, with: [guest], turn_s: 1.5}
  - {t: 79.5, entity: guest, stimulus: point, duration_s: 2.0, target: fridge}
  - {t: 82.0, entity: fridge, stimulus: open, duration_s: 3.0}
  - {t: 86.0, entity: host, stimulus: wave, duration_s: 2.0}
  - {t: 88.5, entity: guest, stimulus: walk, duration_s: 3.0, to_deg: 70.0}
  - {t: 92.0, entity: guest, stimulus: exit, duration_s: 2.5, to_deg: 115.0}
  - {t: 95.0, entity: host, stimulus: speak, duration_s: 2.5}
  - {t: 98.0, entity: window, stimulus: car, duration_s: 3.0}
  - {t: 102.0, entity: kettle, stimulus: boil, duration_s: 5.0}
  - {t: 104.0, entity: host, stimulus: walk, duration_s: 2.0, to_deg: -25.0}
  - {t: 107.0, entity: kettle, stimulus: click, duration_s: 0.8}
  - {t: 109.0, entity: guest, stimulus: enter, duration_s: 3.0, from_deg: 110.0, to_deg: 35.0}
  - {t: 112.5, entity: guest, stimulus: speak, duration_s: 3.0}
  - {t: 116.0, entity: radio, stimulus: play, duration_s: 8.0}
  - {t: 117.0, entity: host, stimulus: point, duration_s: 2.0, target: radio}
  - {t: 120.0, entity: host, stimulus: converse, duration_s: 8.0, with: [guest], turn_s: 2.0}
  - {t: 128.5, entity: fridge, stimulus: open, duration_s: 3.0}
  - {t: 132.0, entity: guest, stimulus: wave, duration_s: 2.0}
  - {t: 135.0, entity: window, stimulus: car, duration_s: 2.5}
  - {t: 138.0, entity: guest, stimulus: walk, duration_s: 3.0, to_deg: 90.0}
  - {t: 142.0, entity: host, stimulus: speak, duration_s: 3.0}
  - {t: 146.0, entity: kettle, stimulus: boil, duration_s: 3.5}
features:
  - {name: host_present, entity: host, kind: present}
  - {name: host_azimuth, entity: host, kind: azimuth}
  - {name: host_action, entity: host, kind: action}
  - {name: host_talking, entity: host, kind: talking}
  - {name: host_pointed_at, entity: host, kind: pointed_at}
  - {name: guest_present, entity: guest, kind: present}
  - {name: guest_azimuth, entity: guest, kind: azimuth}
  - {name: guest_action, entity: guest, kind: action}
  - {name: guest_talking, entity: guest, kind: talking}
  - {name: guest_pointed_at, entity: guest, kind: pointed_at}
  - {name: kettle_boil, entity: kettle, kind: stimulus, stimuli: [boil]}
  - {name: kettle_click, entity: kettle, kind: stimulus, stimuli: [click]}
  - {name: fridge_door, entity: fridge, kind: stimulus, stimuli: [open]}
  - {name: radio, entity: radio, kind: stimulus, stimuli: [play]}
  - {name: window_car, entity: window, kind: stimulus, stimuli: [car]}
  - {name: window_pointed, entity: window, kind: pointed_at}
