# a point in normalised image coordinates (0..1, origin top left) and its confidence
float32 x
float32 y
float32 c
