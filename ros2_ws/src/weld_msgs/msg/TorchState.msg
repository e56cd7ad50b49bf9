# The MIG torch: its state machine, set-points and the last fault.

std_msgs/Header header

uint8 STATE_UNKNOWN=0
uint8 STATE_IDLE=1        # gas, wire and arc off
uint8 STATE_PREFLOW=2     # shielding gas flowing before the arc strikes
uint8 STATE_ARC_ON=3      # arc lit, wire feeding
uint8 STATE_POSTFLOW=4    # arc off, gas still flowing to shield the crater
uint8 STATE_FAULT=5       # arc off; needs a reset; fault says why

uint8 state                # one of STATE_*
bool arc_on                # true only in STATE_ARC_ON
bool gas_on                # shielding gas valve open
float64 wire_feed_speed    # [m/s] wire feed speed set-point (0 when the arc is off)
float64 voltage            # [V] arc voltage set-point (0 when the arc is off)
string backend             # which welder backend, e.g. 'sim' or 'relay:/dev/ttyUSB1'
string fault               # why the torch is in FAULT, or ''
