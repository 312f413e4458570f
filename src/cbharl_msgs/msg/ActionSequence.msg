# The actions one role of a case performs, in order (RobotCommand ACTION_* constants).

uint8[] actions
