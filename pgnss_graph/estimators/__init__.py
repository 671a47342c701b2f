"""Estimators: GNSS graph (batch LM, iSAM2 fixed-lag), and the reference UKF."""
