"""Deploy side: camera profiles, the class width table, EKF tracking, similar-triangle ranging, the detect runtime."""
