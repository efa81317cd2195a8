# The simulated studio's calibration board (the `charuco` scene): OpenCV 4.6 ChArUco layout.
type: charuco
rows: 11          # squares down the board (odd: OpenCV 4.6's layout)
cols: 9           # squares across
square_m: 0.10
marker_m: 0.075
dictionary: DICT_4X4_50
thickness_m: 0.006  # the printed face lies this far above the floor when the board lies on it
