# A room with no study (issue #24 §3): the robot's own lab, where nobody's head was ever recorded. The
# pooled pointer (trained on every room of params.yaml `studies`) is laid out for it by the pooled-export
# stage (params.yaml package.room), registered as gazemimic-pooled, and shipped with
# `package.scenario: pooled`. Its timeline is only what `gazemimic robot --perception replay:` plays; the
# live sources (Kinect UDP, ROS 2) fill its three person slots and its objects' stimuli from perception.
#
# Angles: signed degrees in the robot's frame, 0 = straight ahead, + = to its right.
name: lab
description: 'the robot lab: three people around a table, the door on the left, a phone on the right'
duration_s: 60.0
step_s: 0.1
near_m: 2.0
class_edges_deg: [-90, -50, -20, 20, 50, 90]
entities:
  - {id: a, kind: person, label: person at the table's left, azimuth_deg: -25.0, distance_m: 1.8, present: true}
  - {id: b, kind: person, label: person at the table's head, azimuth_deg: 5.0, distance_m: 2.2, present: true}
  - {id: c, kind: person, label: a visitor, azimuth_deg: -70.0, distance_m: 3.5, present: false}
  - {id: door, kind: object, label: door, azimuth_deg: -70.0, distance_m: 3.5, stimuli: {open: [visual, sound], knock: [sound]}}
  - {id: phone, kind: object, label: desk phone, azimuth_deg: 60.0, distance_m: 2.0, stimuli: {ring: [sound]}}
events:
  - {t: 1.0, entity: a, stimulus: speak, duration_s: 3.0}
  - {t: 5.0, entity: b, stimulus: speak, duration_s: 3.0}
  - {t: 9.0, entity: door, stimulus: knock, duration_s: 1.0}
  - {t: 10.5, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 11.0, entity: c, stimulus: enter, duration_s: 3.0, from_deg: -70.0, to_deg: -45.0}
  - {t: 14.5, entity: c, stimulus: wave, duration_s: 2.0}
  - {t: 17.0, entity: a, stimulus: converse, duration_s: 6.0, with: [c], turn_s: 2.0}
  - {t: 24.0, entity: phone, stimulus: ring, duration_s: 3.0}
  - {t: 27.5, entity: b, stimulus: point, duration_s: 2.0, target: phone}
  - {t: 31.0, entity: b, stimulus: walk, duration_s: 3.0, to_deg: 35.0}
  - {t: 35.0, entity: c, stimulus: speak, duration_s: 3.0}
  - {t: 39.0, entity: a, stimulus: wave, duration_s: 2.0}
  - {t: 42.0, entity: c, stimulus: walk, duration_s: 2.5, to_deg: -65.0}
  - {t: 44.0, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 44.5, entity: c, stimulus: exit, duration_s: 2.5, to_deg: -90.0}
  - {t: 48.0, entity: b, stimulus: speak, duration_s: 3.0}
  - {t: 52.0, entity: phone, stimulus: ring, duration_s: 2.5}
  - {t: 55.0, entity: a, stimulus: speak, duration_s: 3.0}
features:
  - {name: a_present, entity: a, kind: present}
  - {name: a_azimuth, entity: a, kind: azimuth}
  - {name: a_action, entity: a, kind: action}
  - {name: a_talking, entity: a, kind: talking}
  - {name: b_present, entity: b, kind: present}
  - {name: b_azimuth, entity: b, kind: azimuth}
  - {name: b_action, entity: b, kind: action}
  - {name: b_talking, entity: b, kind: talking}
  - {name: c_present, entity: c, kind: present}
  - {name: c_azimuth, entity: c, kind: azimuth}
  - {name: c_action, entity: c, kind: action}
  - {name: c_talking, entity: c, kind: talking}
  - {name: door_open, entity: door, kind: stimulus, stimuli: [open]}
  - {name: door_knock, entity: door, kind: stimulus, stimuli: [knock]}
  - {name: phone_ring, entity: phone, kind: stimulus, stimuli: [ring]}
