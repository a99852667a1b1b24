# FM3: all six channels.
name: fm3
channels: [x, v, x_prev, v_prev, dx, dv]
