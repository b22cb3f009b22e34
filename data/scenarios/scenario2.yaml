# Scenario 2 of Vahedi et al.: the 360-degree video filmed in the lab, viewed on a Meta Quest 2.
#
# RECONSTRUCTION. The paper gives: four people (two women, two men) entering and exiting the room,
# walking, having conversations, waving and pointing at objects; an object falling, a screen turning
# on with static and with news, a door opening and closing, knocking, mobile-phone alerts and a phone
# ringing, at various angles and overlapping human stimuli; about 2 minutes; 4 features per person +
# 8 non-human channels; 7 gaze classes. The sequence below - who does what when, every azimuth,
# distance, onset and duration, and the layout of the room (door on the right, screen on the left) -
# is our reconstruction of "a more natural sequence of events", not the study's video.
#
# Angles: signed degrees in the viewer's frame, 0 = straight ahead, + = to the viewer's right
# (the paper's 90 deg = 0 here). Distances in metres from the camera.
#
# Feature columns (the model input, in this order; all floats, 0/1 for on/off):
#   P_present    1 while person P (w1, w2 = women, m1, m2 = men) is in the room
#   P_azimuth    azimuth / 90 deg, clipped to [-1, 1]; 0 while absent (read it with P_present)
#   P_action     action code / 6 in [0, 1]: 0 idle, 1 walking, 2 waving, 3 arms crossed,
#                4 conversation, 5 entering/exiting, 6 pointing
#   P_talking    1 while person P speaks
#   door_open    1 while the door opens        door_close    1 while it closes
#   knock        1 while someone knocks         screen_static 1 while the screen shows static
#   screen_news  1 while the screen shows news  phone_ring    1 while the desk phone rings
#   phone_alert  1 while a mobile phone alerts  object_fall   1 while an object falls from the shelf
name: scenario2
description: '360-degree video: two women and two men in the lab, with non-human stimuli'
duration_s: 120.0
step_s: 0.1
near_m: 2.5
# The gaze classes: their edges in degrees; yaw beyond the outer edges falls in the outer classes. The
# paper gives the class count (7) but not the edges: these are ours. params.yaml `labels.scenario2.edges`
# overrides them.
class_edges_deg: [-90, -64, -38, -13, 13, 38, 64, 90]
entities:
  - {id: w1, kind: person, label: woman 1, azimuth_deg: -30.0, distance_m: 2.0, present: true}
  - {id: w2, kind: person, label: woman 2, azimuth_deg: 75.0, distance_m: 4.5, present: false}
  - {id: m1, kind: person, label: man 1, azimuth_deg: 10.0, distance_m: 3.0, present: true}
  - {id: m2, kind: person, label: man 2, azimuth_deg: 75.0, distance_m: 4.5, present: false}
  - {id: door, kind: object, label: door, azimuth_deg: 72.0, distance_m: 4.5, stimuli: {open: [visual, sound], close: [visual, sound], knock: [sound]}}
  - {id: screen, kind: object, label: wall screen, azimuth_deg: -55.0, distance_m: 3.5, stimuli: {static: [visual, sound], news: [visual, sound]}}
  - {id: phone, kind: object, label: desk phone, azimuth_deg: 45.0, distance_m: 2.5, stimuli: {ring: [sound]}}
  - {id: mobile, kind: object, label: mobile phone on the table, azimuth_deg: -20.0, distance_m: 1.5, stimuli: {alert: [sound]}}
  - {id: shelf, kind: object, label: shelf an object falls from, azimuth_deg: -80.0, distance_m: 2.5, stimuli: {fall: [visual, sound]}}
events:
  - {t: 0.5, entity: w1, stimulus: converse, duration_s: 6.0, with: [m1], turn_s: 2.0}
  - {t: 6.0, entity: door, stimulus: knock, duration_s: 1.0}
  - {t: 7.2, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 7.5, entity: w2, stimulus: enter, duration_s: 3.0, from_deg: 72.0, to_deg: 40.0}
  - {t: 10.5, entity: door, stimulus: close, duration_s: 1.5}
  - {t: 11.0, entity: w2, stimulus: wave, duration_s: 2.5}
  - {t: 11.5, entity: w2, stimulus: speak, duration_s: 2.5}
  - {t: 14.5, entity: m1, stimulus: walk, duration_s: 2.5, to_deg: -5.0}
  - {t: 17.0, entity: screen, stimulus: static, duration_s: 4.0}
  - {t: 18.0, entity: w1, stimulus: point, duration_s: 2.5, target: screen}
  - {t: 22.0, entity: screen, stimulus: news, duration_s: 6.0}
  - {t: 24.0, entity: m1, stimulus: speak, duration_s: 3.0}
  - {t: 28.0, entity: mobile, stimulus: alert, duration_s: 1.0}
  - {t: 30.0, entity: w2, stimulus: converse, duration_s: 6.0, with: [w1], turn_s: 2.0}
  - {t: 36.5, entity: shelf, stimulus: fall, duration_s: 2.0}
  - {t: 39.0, entity: m1, stimulus: walk, duration_s: 2.5, to_deg: 60.0}
  - {t: 41.0, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 41.5, entity: m1, stimulus: exit, duration_s: 2.0, to_deg: 100.0}
  - {t: 44.0, entity: door, stimulus: close, duration_s: 1.5}
  - {t: 45.5, entity: phone, stimulus: ring, duration_s: 3.0}
  - {t: 46.5, entity: w2, stimulus: walk, duration_s: 2.0, to_deg: 50.0}
  - {t: 49.0, entity: w2, stimulus: speak, duration_s: 4.0}
  - {t: 53.5, entity: w1, stimulus: wave, duration_s: 2.0}
  - {t: 55.5, entity: door, stimulus: knock, duration_s: 1.0}
  - {t: 56.8, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 57.0, entity: m2, stimulus: enter, duration_s: 3.0, from_deg: 72.0, to_deg: 20.0}
  - {t: 60.0, entity: door, stimulus: close, duration_s: 1.5}
  - {t: 60.5, entity: m2, stimulus: speak, duration_s: 3.0}
  - {t: 61.0, entity: w1, stimulus: arms_crossed, duration_s: 6.0}
  - {t: 64.0, entity: m2, stimulus: converse, duration_s: 6.0, with: [w1], turn_s: 2.0}
  - {t: 70.5, entity: m2, stimulus: point, duration_s: 2.5, target: screen}
  - {t: 71.0, entity: screen, stimulus: static, duration_s: 3.0}
  - {t: 74.5, entity: mobile, stimulus: alert, duration_s: 1.0}
  - {t: 76.0, entity: w2, stimulus: walk, duration_s: 3.0, to_deg: -45.0}
  - {t: 79.5, entity: w2, stimulus: point, duration_s: 2.5, target: shelf}
  - {t: 82.5, entity: shelf, stimulus: fall, duration_s: 2.0}
  - {t: 85.0, entity: m2, stimulus: wave, duration_s: 2.0}
  - {t: 85.5, entity: m2, stimulus: speak, duration_s: 2.5}
  - {t: 88.5, entity: phone, stimulus: ring, duration_s: 2.5}
  - {t: 91.0, entity: w1, stimulus: walk, duration_s: 2.5, to_deg: 60.0}
  - {t: 93.0, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 93.5, entity: w1, stimulus: exit, duration_s: 2.0, to_deg: 100.0}
  - {t: 96.0, entity: door, stimulus: close, duration_s: 1.5}
  - {t: 97.0, entity: w2, stimulus: converse, duration_s: 7.0, with: [m2], turn_s: 2.0}
  - {t: 104.5, entity: screen, stimulus: news, duration_s: 6.0}
  - {t: 105.5, entity: m2, stimulus: point, duration_s: 2.0, target: screen}
  - {t: 109.5, entity: door, stimulus: knock, duration_s: 1.0}
  - {t: 110.8, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 111.0, entity: m1, stimulus: enter, duration_s: 3.0, from_deg: 72.0, to_deg: 15.0}
  - {t: 114.0, entity: door, stimulus: close, duration_s: 1.5}
  - {t: 114.5, entity: m1, stimulus: speak, duration_s: 3.0}
  - {t: 117.0, entity: mobile, stimulus: alert, duration_s: 1.0}
  - {t: 118.0, entity: w2, stimulus: wave, duration_s: 2.0}
features:
  - {name: w1_present, entity: w1, kind: present}
  - {name: w1_azimuth, entity: w1, kind: azimuth}
  - {name: w1_action, entity: w1, kind: action}
  - {name: w1_talking, entity: w1, kind: talking}
  - {name: w2_present, entity: w2, kind: present}
  - {name: w2_azimuth, entity: w2, kind: azimuth}
  - {name: w2_action, entity: w2, kind: action}
  - {name: w2_talking, entity: w2, kind: talking}
  - {name: m1_present, entity: m1, kind: present}
  - {name: m1_azimuth, entity: m1, kind: azimuth}
  - {name: m1_action, entity: m1, kind: action}
  - {name: m1_talking, entity: m1, kind: talking}
  - {name: m2_present, entity: m2, kind: present}
  - {name: m2_azimuth, entity: m2, kind: azimuth}
  - {name: m2_action, entity: m2, kind: action}
  - {name: m2_talking, entity: m2, kind: talking}
  - {name: door_open, entity: door, kind: stimulus, stimuli: [open]}
  - {name: door_close, entity: door, kind: stimulus, stimuli: [close]}
  - {name: knock, entity: door, kind: stimulus, stimuli: [knock]}
  - {name: screen_static, entity: screen, kind: stimulus, stimuli: [static]}
  - {name: screen_news, entity: screen, kind: stimulus, stimuli: [news]}
  - {name: phone_ring, entity: phone, kind: stimulus, stimuli: [ring]}
  - {name: phone_alert, entity: mobile, kind: stimulus, stimuli: [alert]}
  - {name: object_fall, entity: shelf, kind: stimulus, stimuli: [fall]}
