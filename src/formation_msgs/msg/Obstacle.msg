# One obstacle in the horizontal plane (a vertical prism in 3-D). Geometry in the world frame, metres.

uint8 SHAPE_CIRCLE=0         # geometry = [center_x, center_y, radius]
uint8 SHAPE_RECTANGLE=1      # geometry = [x, y, width, height], (x, y) the lower-left corner (paper, section 5)
uint8 SHAPE_POLYGON=2        # geometry = [x1, y1, x2, y2, ...], a simple polygon (either orientation)

string id                    # unique name
uint8 shape                  # SHAPE_*
float64[] geometry           # see SHAPE_* [m]
bool active                  # true while the obstacle exists (between appear_at and vanish_at)
float64 appear_at            # time it appears [s]; -inf = from the start
float64 vanish_at            # time it vanishes [s]; +inf = never
