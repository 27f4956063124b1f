set terminal pngcairo size 900,560
set output '/tmp/bench-full/plots/pareto_quadrics.png'
set title 'speed against error: quadrics'
set xlabel 'render time (s, wall, without process start-up)'
set ylabel 'RMSE against the reference'
set logscale xy
set grid
set key top right box opaque
set lmargin at screen 0.12
set rmargin at screen 0.97
set bmargin at screen 0.11
set tmargin at screen 0.92
set xrange [1e-2:1e-0]
set yrange [1e-4:1e-1]
set label 1 "SR=8" at graph 0.2051, graph 0.4206 left tc rgb '#1f77b4' front
set label 2 "SR=4" at graph 0.2574, graph 0.4537 left tc rgb '#1f77b4' front
set label 3 "SR=2" at graph 0.2443, graph 0.3798 left tc rgb '#1f77b4' front
set label 4 "SR=0.5" at graph 0.3817, graph 0.4473 left tc rgb '#1f77b4' front
set label 5 "SR=0.25" at graph 0.4915, graph 0.4117 left tc rgb '#1f77b4' front
set label 6 "PS=1" at graph 0.2549, graph 0.7218 left tc rgb '#d62728' front
set label 7 "PS=2" at graph 0.2617, graph 0.5468 left tc rgb '#d62728' front
set label 8 "PS=8" at graph 0.5217, graph 0.2735 left tc rgb '#d62728' front
plot '/tmp/bench-full/plots/pareto_quadrics_front.dat' using 1:2 with lines lw 2 lc rgb '#999999' title 'Pareto front', '/tmp/bench-full/plots/pareto_quadrics_ShadingRate.dat' using 1:2 with linespoints pt 7 lc rgb '#1f77b4' title 'ShadingRate', '/tmp/bench-full/plots/pareto_quadrics_PixelSamples.dat' using 1:2 with linespoints pt 5 lc rgb '#d62728' title 'PixelSamples', '/tmp/bench-full/plots/pareto_quadrics_default.dat' using 1:2 with points pt 6 ps 3 lw 2 lc rgb 'black' title 'default (SR 1, PS 4)'
unset label
unset logscale xy
unset xrange
unset yrange
set key default
unset lmargin
unset rmargin
unset bmargin
unset tmargin
set terminal pngcairo size 900,560
set output '/tmp/bench-full/plots/pareto_polygons.png'
set title 'speed against error: polygons'
set xlabel 'render time (s, wall, without process start-up)'
set ylabel 'RMSE against the reference'
set logscale xy
set grid
set key top right box opaque
set lmargin at screen 0.12
set rmargin at screen 0.97
set bmargin at screen 0.11
set tmargin at screen 0.92
set xrange [1e-2:1e-0]
set yrange [1e-4:1e-1]
set label 1 "SR=8" at graph 0.2303, graph 0.4012 left tc rgb '#1f77b4' front
set label 2 "SR=4" at graph 0.2598, graph 0.3643 left tc rgb '#1f77b4' front
set label 3 "SR=2" at graph 0.2830, graph 0.4529 left tc rgb '#1f77b4' front
set label 4 "SR=0.5" at graph 0.3612, graph 0.4344 left tc rgb '#1f77b4' front
set label 5 "SR=0.25" at graph 0.4031, graph 0.3985 left tc rgb '#1f77b4' front
set label 6 "PS=1" at graph 0.2433, graph 0.7103 left tc rgb '#d62728' front
set label 7 "PS=2" at graph 0.2707, graph 0.5454 left tc rgb '#d62728' front
set label 8 "PS=8" at graph 0.4307, graph 0.2475 left tc rgb '#d62728' front
plot '/tmp/bench-full/plots/pareto_polygons_front.dat' using 1:2 with lines lw 2 lc rgb '#999999' title 'Pareto front', '/tmp/bench-full/plots/pareto_polygons_ShadingRate.dat' using 1:2 with linespoints pt 7 lc rgb '#1f77b4' title 'ShadingRate', '/tmp/bench-full/plots/pareto_polygons_PixelSamples.dat' using 1:2 with linespoints pt 5 lc rgb '#d62728' title 'PixelSamples', '/tmp/bench-full/plots/pareto_polygons_default.dat' using 1:2 with points pt 6 ps 3 lw 2 lc rgb 'black' title 'default (SR 1, PS 4)'
unset label
unset logscale xy
unset xrange
unset yrange
set key default
unset lmargin
unset rmargin
unset bmargin
unset tmargin
set terminal pngcairo size 900,560
set output '/tmp/bench-full/plots/pareto_transparent.png'
set title 'speed against error: transparent'
set xlabel 'render time (s, wall, without process start-up)'
set ylabel 'RMSE against the reference'
set logscale xy
set grid
set key top right box opaque
set lmargin at screen 0.12
set rmargin at screen 0.97
set bmargin at screen 0.11
set tmargin at screen 0.92
set xrange [1e-2:1e-0]
set yrange [1e-4:1e-1]
set label 1 "SR=8" at graph 0.3675, graph 0.3916 left tc rgb '#1f77b4' front
set label 2 "SR=4" at graph 0.3950, graph 0.3555 left tc rgb '#1f77b4' front
set label 3 "SR=2" at graph 0.4248, graph 0.4426 left tc rgb '#1f77b4' front
set label 4 "SR=0.5" at graph 0.5230, graph 0.4236 left tc rgb '#1f77b4' front
set label 5 "SR=0.25" at graph 0.5871, graph 0.3872 left tc rgb '#1f77b4' front
set label 6 "PS=1" at graph 0.2806, graph 0.6917 left tc rgb '#d62728' front
set label 7 "PS=2" at graph 0.3361, graph 0.5245 left tc rgb '#d62728' front
set label 8 "PS=8" at graph 0.6594, graph 0.2350 left tc rgb '#d62728' front
plot '/tmp/bench-full/plots/pareto_transparent_front.dat' using 1:2 with lines lw 2 lc rgb '#999999' title 'Pareto front', '/tmp/bench-full/plots/pareto_transparent_ShadingRate.dat' using 1:2 with linespoints pt 7 lc rgb '#1f77b4' title 'ShadingRate', '/tmp/bench-full/plots/pareto_transparent_PixelSamples.dat' using 1:2 with linespoints pt 5 lc rgb '#d62728' title 'PixelSamples', '/tmp/bench-full/plots/pareto_transparent_default.dat' using 1:2 with points pt 6 ps 3 lw 2 lc rgb 'black' title 'default (SR 1, PS 4)'
unset label
unset logscale xy
unset xrange
unset yrange
set key default
unset lmargin
unset rmargin
unset bmargin
unset tmargin
set terminal pngcairo size 800,500
set output '/tmp/bench-full/plots/memory.png'
set title 'peak memory against image width'
set xlabel 'image width (pixels)'
set ylabel 'peak resident memory (MB, log scale)'
set logscale x 2
set logscale y 10
set grid
set key top left
plot '/tmp/bench-full/plots/memory.dat' using 1:2 with linespoints lw 2 title 'bucketed (32x32)', '/tmp/bench-full/plots/memory_full.dat' using 1:2 with linespoints lw 2 title 'one full-frame bucket'
unset logscale x
unset logscale y
set key default
set output '/tmp/bench-full/plots/threads.png'
set title 'speed-up against one thread (2 cores)'
set xlabel 'threads'
set ylabel 'speed-up'
set xtics 1
set yrange [0:*]
set key top left
plot x with lines dt 2 lc rgb '#999999' title 'ideal', for [s in 'quadrics polygons transparent large'] '/tmp/bench-full/plots/threads.dat' using 1:(strcol(3) eq s ? $2 : 1/0) with linespoints lw 2 title s
unset xtics
set xtics
set key default
set output '/tmp/bench-full/plots/mps.png'
set title 'micropolygons per second (default settings, 2 threads)'
set style data histograms
set style fill solid
set ylabel 'millions per second'
unset xlabel
set yrange [0:*]
plot '/tmp/bench-full/plots/mps.dat' using 2:xtic(1) notitle
