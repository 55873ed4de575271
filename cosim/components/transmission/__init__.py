"""Transmissions between the pendulum's transducer shaft and the generator: a gear train
(:mod:`.gear`) and a freewheel winding a spiral spring with a release mechanism
(:mod:`.freewheel`).  Both have the same two shaft ports, so they chain (pendulum -> gear ->
freewheel -> generator): the input side receives a speed and answers torque, its Jacobian and
the inertia it carries, as the generator does; the output side gives a speed and receives
those three."""
