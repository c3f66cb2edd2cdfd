"""``groundstation commission``: from a stock preset to a measured, tuned and verified vehicle, in one command.

The stages, each resumable (its result is kept in ``DIR/commission.json``, so a
second run reuses what was already measured):

1. ``checks``: the link (heartbeat, streams asked for and delivered, IMU, EKF,
   GCS system id, signing) and the frame (``FRAME_CONFIG``, ``SERVOn_FUNCTION``,
   ``MOT_n_DIRECTION`` against the preset's thrusters and allocation);
2. ``measure``: IMU noise and bias, depth noise and offset at a hold, the
   actuation delay (command -> IMU response), the ESCs' zero zone and the heave
   thrust map (open-loop throttle steps between PD holds);
3. ``identify``: the heave and yaw excitations under PD and their fits
   (``groundstation.identify``), with the thrusters as measured;
4. ``tune``: the existing CMA-ES search (``study.tune``) on a twin: our
   simulator with the fitted model and the measured delay, rates and noise,
   on a hold, a buoyancy step, waves and a depth change, for RPD and its
   rivals with the same budget;
5. ``write``: ``DIR/<name>.toml`` (extends the base: identification with
   intervals, estimator, link, axes, gains, where each number came from);
6. ``verify``: that preset flown as ``groundstation run`` flies it, then
   ArduSub's ALT_HOLD flown as a pilot flies it, the same hold, depth change,
   buoyancy step (SITL) and sway input; ``DIR/report.md``.

Safety (``vehicle.VehicleSession``): the depth envelope, the TUI's e-stop at
any time, an abort on a FAILSAFE or on a fit that fails its guards, and on
Ctrl-C or any abort the vehicle disarmed and every parameter the command
changed (MAV_GCS_SYSID, stream rates, SIM_BUOYANCY) restored.
"""
