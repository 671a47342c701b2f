"""GTSAM factors, one module per measurement model.

Every model has an explicit numpy error function (``*_error``) used by tests against numerical
derivatives; where GTSAM ships a native factor for exactly the same model the builder returns the
native one (C++ speed), otherwise a ``gtsam.CustomFactor`` with analytic Jacobians.

Keys (``keys.py``): X(k) Pose3 T_enu_body, V(k) Point3 body velocity in ENU, one receiver clock
per constellation (seconds), D(k) common clock drift (s/s), K(k) per-epoch base-rover clock
difference for single-differenced pseudoranges.
"""
