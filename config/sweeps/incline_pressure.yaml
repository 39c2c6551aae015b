# The paper's flat test over slope x pressure: where does the crawl stop? 9 x 5 designs.
scene: flat
cycles: 5
parameters:
  incline.angle_deg: {start: 0, stop: 20, num: 9}
  gait.target_pressure_pa: [3000, 4500, 6000, 9000, 12000]
