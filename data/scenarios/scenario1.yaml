# Scenario 1 of Vahedi et al.: the 3D animation (Unity), viewed on a Meta Quest 2.
#
# RECONSTRUCTION. The paper gives: three identical characters, 48 combinations of human and
# non-human stimuli of about 5 s each (about 4 min), characters between -90 and +90 deg at varying
# distances (mostly in the centre, 160-200 deg in Unity's frame = -20..+20 deg here), Table I's
# stimuli, non-human stimuli mostly at the corners and overlapping human ones, 6 features per
# character + 6 non-human channels, 6 gaze classes. Everything below that is more specific - the
# order of the 48 segments, every azimuth, distance, onset and duration, which non-human stimulus
# overlaps which human one, and the grouping of Table I's 8 non-human stimuli into 6 channels
# (door: opening/closing/doorbell; ringing: phone and alarm clock on one side table) - is our
# reconstruction, not the study's timeline.
#
# Angles: signed degrees in the viewer's frame, 0 = straight ahead, + = to the viewer's right
# (Unity's 180 deg = 0 here). Distances in metres from the viewer.
#
# Feature columns (the model input, in this order; all floats, 0/1 for on/off):
#   cN_present     1 while character N is in the scene, else 0
#   cN_azimuth     azimuth / 90 deg, clipped to [-1, 1]; 0 while absent (read it with cN_present)
#   cN_near        1 while character N is closer than near_m (2.5 m), else 0
#   cN_action      action code / 6 in [0, 1]: 0 idle, 1 walking, 2 waving, 3 arms crossed,
#                  4 conversation, 5 entering/exiting, 6 pointing (the predecessor code's codes)
#   cN_talking     1 while character N speaks
#   cN_pointed_at  1 while another character points at character N
#   tv_news        1 while the TV shows the news (with sound)
#   tv_static      1 while the TV shows static (with noise)
#   door           1 while the door opens, closes or the doorbell rings
#   footsteps      1 while footsteps are heard from the corridor
#   ringing        1 while the phone rings or the alarm clock sounds (same side table)
#   ball           1 while the ball falls and rolls
name: scenario1
description: '3D animation: three identical characters and non-human stimuli, 48 segments
  of 5 s'
duration_s: 240.0
step_s: 0.1
near_m: 2.5
# The gaze classes: their edges in degrees; yaw beyond the outer edges falls in the outer classes. The
# paper gives the class count (6) but not the edges: these are ours. params.yaml `labels.scenario1.edges`
# overrides them.
class_edges_deg: [-90, -60, -30, 0, 30, 60, 90]
entities:
  - {id: c1, kind: person, label: character 1 (left), azimuth_deg: -40.0, distance_m: 2.0}
  - {id: c2, kind: person, label: character 2 (centre), azimuth_deg: 18.0, distance_m: 3.5}
  - {id: c3, kind: person, label: character 3 (right), azimuth_deg: 42.0, distance_m: 2.8}
  - {id: tv, kind: object, label: television, azimuth_deg: -72.0, distance_m: 4.0, stimuli: {news: [visual, sound], static: [visual, sound]}}
  - {id: door, kind: object, label: door, azimuth_deg: 75.0, distance_m: 4.5, stimuli: {open: [visual, sound], close: [visual, sound], bell: [sound]}}
  - {id: corridor, kind: object, label: footsteps in the corridor, azimuth_deg: 85.0, distance_m: 6.0, stimuli: {footsteps: [sound]}}
  - {id: table, kind: object, label: side table with phone and alarm clock, azimuth_deg: -80.0, distance_m: 2.0, stimuli: {ring: [sound], alarm: [sound]}}
  - {id: ball, kind: object, label: ball falling from a shelf and rolling, azimuth_deg: 55.0, distance_m: 3.0, stimuli: {fall: [visual, sound]}}
events:
  - {t: 0.5, entity: c1, stimulus: speak, duration_s: 3.5}
  - {t: 1.5, entity: tv, stimulus: news, duration_s: 3.0}
  - {t: 5.5, entity: c2, stimulus: walk, duration_s: 3.0, to_deg: 45.0}
  - {t: 10.5, entity: c3, stimulus: wave, duration_s: 3.0}
  - {t: 11.0, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 15.3, entity: c1, stimulus: arms_crossed, duration_s: 4.5}
  - {t: 16.0, entity: c1, stimulus: speak, duration_s: 3.0}
  - {t: 18.0, entity: tv, stimulus: static, duration_s: 2.0}
  - {t: 20.3, entity: c2, stimulus: converse, duration_s: 4.5, with: [c1], turn_s: 1.5}
  - {t: 25.5, entity: c3, stimulus: point, duration_s: 2.5, target: c1}
  - {t: 27.5, entity: table, stimulus: ring, duration_s: 2.5}
  - {t: 30.5, entity: c1, stimulus: walk, duration_s: 3.0, to_deg: -45.0}
  - {t: 31.0, entity: ball, stimulus: fall, duration_s: 2.0}
  - {t: 35.5, entity: c2, stimulus: wave, duration_s: 3.0}
  - {t: 35.5, entity: c2, stimulus: speak, duration_s: 3.0}
  - {t: 40.5, entity: c3, stimulus: exit, duration_s: 3.0, to_deg: 100.0}
  - {t: 41.5, entity: door, stimulus: bell, duration_s: 1.5}
  - {t: 45.3, entity: c3, stimulus: enter, duration_s: 3.0, from_deg: 100.0, to_deg: 18.0}
  - {t: 47.5, entity: table, stimulus: alarm, duration_s: 2.5}
  - {t: 50.3, entity: c2, stimulus: arms_crossed, duration_s: 4.5}
  - {t: 55.5, entity: c3, stimulus: walk, duration_s: 3.0, to_distance_m: 1.5}
  - {t: 58.0, entity: corridor, stimulus: footsteps, duration_s: 2.0}
  - {t: 60.5, entity: c1, stimulus: stand, duration_s: 4.0}
  - {t: 61.5, entity: door, stimulus: close, duration_s: 1.5}
  - {t: 65.5, entity: c2, stimulus: point, duration_s: 2.5, target: c1}
  - {t: 70.3, entity: c3, stimulus: converse, duration_s: 4.5, with: [c1], turn_s: 1.5}
  - {t: 71.0, entity: tv, stimulus: news, duration_s: 3.0}
  - {t: 75.5, entity: c1, stimulus: speak, duration_s: 3.5}
  - {t: 78.0, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 80.5, entity: c2, stimulus: speak, duration_s: 3.5}
  - {t: 85.5, entity: c3, stimulus: walk, duration_s: 3.0, to_deg: -18.0}
  - {t: 87.5, entity: tv, stimulus: static, duration_s: 2.5}
  - {t: 90.5, entity: c1, stimulus: wave, duration_s: 3.0}
  - {t: 91.0, entity: table, stimulus: ring, duration_s: 3.0}
  - {t: 95.3, entity: c2, stimulus: arms_crossed, duration_s: 4.5}
  - {t: 96.0, entity: c2, stimulus: speak, duration_s: 3.0}
  - {t: 100.3, entity: c3, stimulus: converse, duration_s: 4.5, with: [c1], turn_s: 1.5}
  - {t: 101.5, entity: ball, stimulus: fall, duration_s: 2.0}
  - {t: 105.5, entity: c1, stimulus: point, duration_s: 2.5, target: c3}
  - {t: 107.5, entity: door, stimulus: bell, duration_s: 1.5}
  - {t: 110.5, entity: c2, stimulus: walk, duration_s: 3.0, to_deg: 18.0}
  - {t: 115.5, entity: c3, stimulus: wave, duration_s: 3.0}
  - {t: 115.5, entity: c3, stimulus: speak, duration_s: 3.0}
  - {t: 118.0, entity: table, stimulus: alarm, duration_s: 2.0}
  - {t: 120.5, entity: c1, stimulus: exit, duration_s: 3.0, to_deg: -100.0}
  - {t: 121.5, entity: corridor, stimulus: footsteps, duration_s: 2.5}
  - {t: 125.3, entity: c1, stimulus: enter, duration_s: 3.0, from_deg: -100.0, to_deg: -45.0}
  - {t: 130.3, entity: c3, stimulus: arms_crossed, duration_s: 4.5}
  - {t: 131.0, entity: door, stimulus: close, duration_s: 1.5}
  - {t: 135.5, entity: c1, stimulus: walk, duration_s: 3.0, to_distance_m: 3.5}
  - {t: 138.0, entity: tv, stimulus: news, duration_s: 2.0}
  - {t: 140.5, entity: c2, stimulus: stand, duration_s: 4.0}
  - {t: 145.5, entity: c3, stimulus: point, duration_s: 2.5, target: c2}
  - {t: 147.5, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 150.3, entity: c1, stimulus: converse, duration_s: 4.5, with: [c2], turn_s: 1.5}
  - {t: 151.0, entity: tv, stimulus: static, duration_s: 3.0}
  - {t: 155.5, entity: c2, stimulus: speak, duration_s: 3.5}
  - {t: 160.5, entity: c3, stimulus: speak, duration_s: 3.5}
  - {t: 161.5, entity: table, stimulus: ring, duration_s: 3.0}
  - {t: 165.5, entity: c1, stimulus: walk, duration_s: 3.0, to_deg: 45.0}
  - {t: 167.5, entity: ball, stimulus: fall, duration_s: 2.0}
  - {t: 170.5, entity: c2, stimulus: wave, duration_s: 3.0}
  - {t: 175.3, entity: c3, stimulus: arms_crossed, duration_s: 4.5}
  - {t: 176.0, entity: c3, stimulus: speak, duration_s: 3.0}
  - {t: 178.0, entity: door, stimulus: bell, duration_s: 1.5}
  - {t: 180.3, entity: c1, stimulus: converse, duration_s: 4.5, with: [c2], turn_s: 1.5}
  - {t: 181.5, entity: table, stimulus: alarm, duration_s: 3.0}
  - {t: 185.5, entity: c2, stimulus: point, duration_s: 2.5, target: c1}
  - {t: 190.5, entity: c3, stimulus: walk, duration_s: 3.0, to_deg: -45.0}
  - {t: 191.0, entity: corridor, stimulus: footsteps, duration_s: 2.5}
  - {t: 195.5, entity: c1, stimulus: wave, duration_s: 3.0}
  - {t: 195.5, entity: c1, stimulus: speak, duration_s: 3.0}
  - {t: 198.0, entity: door, stimulus: close, duration_s: 1.5}
  - {t: 200.5, entity: c2, stimulus: exit, duration_s: 3.0, to_deg: 100.0}
  - {t: 205.3, entity: c2, stimulus: enter, duration_s: 3.0, from_deg: 100.0, to_deg: 18.0}
  - {t: 207.5, entity: tv, stimulus: news, duration_s: 2.5}
  - {t: 210.3, entity: c1, stimulus: arms_crossed, duration_s: 4.5}
  - {t: 211.0, entity: door, stimulus: open, duration_s: 1.5}
  - {t: 215.5, entity: c2, stimulus: walk, duration_s: 3.0, to_distance_m: 1.5}
  - {t: 220.5, entity: c3, stimulus: stand, duration_s: 4.0}
  - {t: 221.5, entity: tv, stimulus: static, duration_s: 3.0}
  - {t: 225.5, entity: c1, stimulus: point, duration_s: 2.5, target: c2}
  - {t: 227.5, entity: table, stimulus: ring, duration_s: 2.5}
  - {t: 230.3, entity: c2, stimulus: converse, duration_s: 4.5, with: [c1], turn_s: 1.5}
  - {t: 235.5, entity: c3, stimulus: speak, duration_s: 3.5}
  - {t: 238.0, entity: ball, stimulus: fall, duration_s: 2.0}
features:
  - {name: c1_present, entity: c1, kind: present}
  - {name: c1_azimuth, entity: c1, kind: azimuth}
  - {name: c1_near, entity: c1, kind: near}
  - {name: c1_action, entity: c1, kind: action}
  - {name: c1_talking, entity: c1, kind: talking}
  - {name: c1_pointed_at, entity: c1, kind: pointed_at}
  - {name: c2_present, entity: c2, kind: present}
  - {name: c2_azimuth, entity: c2, kind: azimuth}
  - {name: c2_near, entity: c2, kind: near}
  - {name: c2_action, entity: c2, kind: action}
  - {name: c2_talking, entity: c2, kind: talking}
  - {name: c2_pointed_at, entity: c2, kind: pointed_at}
  - {name: c3_present, entity: c3, kind: present}
  - {name: c3_azimuth, entity: c3, kind: azimuth}
  - {name: c3_near, entity: c3, kind: near}
  - {name: c3_action, entity: c3, kind: action}
  - {name: c3_talking, entity: c3, kind: talking}
  - {name: c3_pointed_at, entity: c3, kind: pointed_at}
  - {name: tv_news, entity: tv, kind: stimulus, stimuli: [news]}
  - {name: tv_static, entity: tv, kind: stimulus, stimuli: [static]}
  - {name: door, entity: door, kind: stimulus, stimuli: [open, close, bell]}
  - {name: footsteps, entity: corridor, kind: stimulus, stimuli: [footsteps]}
  - {name: ringing, entity: table, kind: stimulus, stimuli: [ring, alarm]}
  - {name: ball, entity: ball, kind: stimulus, stimuli: [fall]}
