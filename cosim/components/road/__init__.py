"""Road roughness: ISO 8608 road profiles (:mod:`.iso8608`) felt at the hub through a
quarter-car suspension (:mod:`.quarter_car`), a block between the wheel drive and the
pendulum."""
