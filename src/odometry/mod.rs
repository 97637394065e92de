//! Odometry: the wheel model (paper (1)–(3)), UMBmark calibration ((4)–(6)) and
//! periodic pose correction (paper §IV, §VI).
