image: "map.png"
mode: scale
resolution: 0.1
origin: [1.5, -2, 0.3]
negate: 1
occupied_thresh: 0.7
free_thresh: 0.2
