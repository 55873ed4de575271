within ;
package TPMSHarvester "Pendulum energy harvester on a car's rim powering a battery-free TPMS (the cosim components in Modelica)"

  package Units "SI types used by the models (self-contained: no Modelica Standard Library needed)"
    type Angle = Real(final quantity="Angle", final unit="rad");
    type AngularVelocity = Real(final quantity="AngularVelocity", final unit="rad/s");
    type AngularAcceleration = Real(final quantity="AngularAcceleration", final unit="rad/s2");
    type Acceleration = Real(final quantity="Acceleration", final unit="m/s2");
    type Velocity = Real(final quantity="Velocity", final unit="m/s");
    type Length = Real(final quantity="Length", final unit="m", min=0);
    type Mass = Real(final quantity="Mass", final unit="kg", min=0);
    type Inertia = Real(final quantity="MomentOfInertia", final unit="kg.m2", min=0);
    type Torque = Real(final quantity="Torque", final unit="N.m");
    type RotationalDamping = Real(final quantity="RotationalDampingConstant", final unit="N.m.s/rad");
    type Voltage = Real(final quantity="ElectricPotential", final unit="V");
    type Current = Real(final quantity="ElectricCurrent", final unit="A");
    type Resistance = Real(final quantity="Resistance", final unit="Ohm");
    type Inductance = Real(final quantity="Inductance", final unit="H");
    type EMFConstant = Real(final quantity="ElectricalTorqueConstant", final unit="V.s/rad");
    type TorqueConstant = Real(final quantity="ElectricalTorqueConstant", final unit="N.m/A");
    type Energy = Real(final quantity="Energy", final unit="J");
    type AccelerationRate = Real(final quantity="DampingCoefficient", final unit="1/s");
  end Units;

  package Interfaces "Connectors: a rotational flange relative to the rim, an electrical pin"
    connector Flange "Rotational flange; phi is measured relative to the rim (the generator housing)"
      Units.Angle phi "angle of the shaft relative to the rim";
      flow Units.Torque tau "torque into the component through the flange";
    end Flange;

    connector Pin "Electrical pin"
      Units.Voltage v "potential";
      flow Units.Current i "current into the component through the pin";
    end Pin;
  end Interfaces;

  package Components "The chain's components: wheel drive, pendulum, DC generator, resistive load"

    model VehicleWheel "Rim kinematics of a car following dx0/dt = V0 (1 - exp(-k t)) (cosim: wheel.vehicle:AnalyticVehicleDrive)"
      parameter Real cruise_speed_kmh(unit="km/h") = 50 "cruise speed V0";
      parameter Units.AccelerationRate accel_rate = 0.25 "acceleration rate k";
      parameter Units.Length rolling_radius = 0.31725 "rolling radius R0 of a 195/65 R15 tyre";
      parameter Units.Angle initial_angle = 0 "wheel angle theta at t = 0";
      output Units.Angle theta "wheel angle (rolling without slip: theta0 - x0/R0)";
      output Units.AngularVelocity theta_d "wheel angular speed";
      output Units.AngularAcceleration theta_dd "wheel angular acceleration";
      output Units.Acceleration hub_accel_x "hub acceleration along the road";
      output Units.Acceleration hub_accel_y "hub vertical acceleration (no road input)";
      Units.Length x0 "distance travelled";
      Units.Velocity v "hub speed";
    protected
      parameter Units.Velocity v0 = cruise_speed_kmh/3.6;
    equation
      x0 = v0/accel_rate*(exp(-accel_rate*time) + accel_rate*time - 1);
      v = v0*(1 - exp(-accel_rate*time));
      hub_accel_x = v0*accel_rate*exp(-accel_rate*time);
      hub_accel_y = 0;
      theta = initial_angle - x0/rolling_radius;
      theta_d = -v/rolling_radius;
      theta_dd = -hub_accel_x/rolling_radius;
    end VehicleWheel;

    model SimplePendulum "Point-mass simple pendulum on the rim, axis parallel to the wheel axis (cosim: pendulum.simple:SimplePendulum)"
      parameter Units.Length pivot_radius = 0.1905 "rim radius R: hub - joint distance";
      parameter Units.Length length = 0.02 "rod length r";
      parameter Units.Mass mass = 0.01 "tip mass m";
      parameter Real gravity(unit="m/s2") = 9.81 "gravitational acceleration g";
      parameter Units.RotationalDamping damping = 0 "viscous joint damping c";
      parameter Units.Angle alpha0 = -1.5707963267948966 "initial joint angle alpha(0)";
      parameter Units.AngularVelocity alpha_rate0 = 0 "initial joint speed";
      input Units.Angle theta "rim angle";
      input Units.AngularVelocity theta_d "rim angular speed";
      input Units.AngularAcceleration theta_dd "rim angular acceleration";
      input Units.Acceleration hub_accel_x "hub acceleration along the road";
      input Units.Acceleration hub_accel_y "hub vertical acceleration";
      Interfaces.Flange shaft "the transducer joint: the generator's shaft";
      Units.Angle alpha(start=alpha0, fixed=true) "joint angle from the rim's radial axis";
      Units.AngularVelocity w(start=alpha_rate0, fixed=true) "joint speed relative to the rim";
      Units.Energy E_kinetic "kinetic energy of the mass relative to the rim";
    equation
      shaft.phi = alpha;
      der(alpha) = w;
      mass*length^2*der(w) = -mass*length*pivot_radius*(theta_d^2*sin(alpha) + theta_dd*cos(alpha))
        - mass*length^2*theta_dd - mass*length*(gravity + hub_accel_y)*cos(theta + alpha)
        + mass*length*hub_accel_x*sin(theta + alpha) - damping*w + shaft.tau;
      E_kinetic = 0.5*mass*length^2*w^2;
    end SimplePendulum;

    model DCGenerator "Permanent-magnet DC generator with RL armature, Portescap 16N78 datasheet values (cosim: generator:DCGenerator)"
      parameter Units.EMFConstant kE = 2.90e-3/(2*3.141592653589793/60) "back-EMF constant";
      parameter Units.TorqueConstant kT = 27.7e-3 "torque constant";
      parameter Units.Resistance R = 60.5 "armature resistance";
      parameter Units.Inductance L = 2.40e-3 "armature inductance";
      parameter Units.Inertia J = 1.18e-7 "rotor inertia";
      parameter Units.Torque friction_torque = 0.08e-3 "Coulomb friction T_c";
      parameter Units.RotationalDamping viscous_friction = (27.7e-3*4.0e-3 - 0.08e-3)/(8200*2*3.141592653589793/60)
        "viscous friction b (fitted to the no-load current)";
      parameter Units.AngularVelocity friction_smoothing = 1 "speed over which Coulomb friction is smoothed";
      input Units.AngularAcceleration housing_accel "angular acceleration of the housing (the rim)";
      Interfaces.Flange shaft "shaft, relative to the housing";
      Interfaces.Pin p "+ terminal";
      Interfaces.Pin n "- terminal";
      Units.AngularVelocity w "shaft speed relative to the housing";
      Units.Current i(start=0, fixed=true) "armature current out of the + terminal";
      Units.Voltage v "terminal voltage";
      Units.Torque tau_electric "electromagnetic torque kT*i";
      Units.Torque tau_friction "friction torque";
    equation
      w = der(shaft.phi);
      v = p.v - n.v;
      L*der(i) = kE*w - R*i - v;
      p.i = -i;
      n.i = i;
      tau_electric = kT*i;
      tau_friction = friction_torque*tanh(w/friction_smoothing) + viscous_friction*w;
      // the rotor turns with the shaft and the housing: its inertia takes J*(absolute acceleration)
      shaft.tau = tau_electric + tau_friction + J*(der(w) + housing_accel);
    end DCGenerator;

    model Resistor "Ohmic load (cosim: electrical.resistor:Resistor)"
      parameter Units.Resistance R = 59 "load resistance (the bench's optimum)";
      Interfaces.Pin p;
      Interfaces.Pin n;
      Units.Voltage v "voltage across the load";
      Units.Current i "current from p to n";
      Units.Energy E_delivered(start=0, fixed=true) "energy dissipated";
    equation
      v = p.v - n.v;
      i = p.i;
      p.i + n.i = 0;
      v = R*i;
      der(E_delivered) = v*i;
    end Resistor;

    model SpeedSource "Drives a flange at a prescribed constant speed relative to the rim"
      parameter Units.AngularVelocity speed = 100 "shaft speed";
      Interfaces.Flange flange;
    equation
      flange.phi = speed*time;
    end SpeedSource;

    model Ground "Zero potential"
      Interfaces.Pin p;
    equation
      p.v = 0;
    end Ground;
  end Components;

  package Systems "Closed models of the full chain"

    model ThesisTransient "The cosim default scenario: 0 -> 50 km/h (k = 0.25 1/s), simple pendulum, 16N78 generator, 59 ohm"
      Components.VehicleWheel wheel;
      Components.SimplePendulum pendulum;
      Components.DCGenerator generator;
      Components.Resistor load(R=59);
      Components.Ground ground;
      Units.Energy harvested = load.E_delivered "electrical energy delivered to the load";
    equation
      connect(wheel.theta, pendulum.theta);
      connect(wheel.theta_d, pendulum.theta_d);
      connect(wheel.theta_dd, pendulum.theta_dd);
      connect(wheel.hub_accel_x, pendulum.hub_accel_x);
      connect(wheel.hub_accel_y, pendulum.hub_accel_y);
      connect(wheel.theta_dd, generator.housing_accel);
      connect(pendulum.shaft, generator.shaft);
      connect(generator.p, load.p);
      connect(generator.n, load.n);
      connect(load.n, ground.p);
    end ThesisTransient;

    model GeneratorStep "Generator driven at a constant relative speed from t = 0 into a resistor: i(t) closed form"
      parameter Units.AngularVelocity speed = 100 "shaft speed";
      Components.SpeedSource drive(speed=speed);
      Components.DCGenerator generator;
      Components.Resistor load(R=59);
      Components.Ground ground;
    equation
      connect(drive.flange, generator.shaft);
      generator.housing_accel = 0;
      connect(generator.p, load.p);
      connect(generator.n, load.n);
      connect(load.n, ground.p);
    end GeneratorStep;
  end Systems;
end TPMSHarvester;
