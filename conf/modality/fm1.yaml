# FM1: adds the previous step's position and velocity.
name: fm1
channels: [x, v, x_prev, v_prev]
