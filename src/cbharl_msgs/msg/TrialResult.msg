# Published on /trial_result once per trial, right after its terminal FieldState.

std_msgs/Header header    # stamp: simulated time at the end of the trial
uint32 trial              # FieldState.trial of the trial that ended
uint8 outcome             # FieldState OUTCOME_* constant
uint32 steps              # ticks the trial lasted
float64 duration          # simulated seconds the trial lasted [s]
float64[] returns         # undiscounted reward summed over the trial, per attacker
uint32[] decisions        # commands accepted during the trial, per attacker
