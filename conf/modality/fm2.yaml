# FM2: adds the change since the previous step.
name: fm2
channels: [x, v, dx, dv]
