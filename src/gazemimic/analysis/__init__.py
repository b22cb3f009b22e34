"""Analysis side pieces: the questionnaire table (the paper's Table VI) and the replay video (Figs. 10/13).

Pipeline-side tools (they may use matplotlib, pandas and onnxruntime); the robot runtime never imports them.
"""
