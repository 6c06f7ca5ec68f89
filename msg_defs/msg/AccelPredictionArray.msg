# Predictions for one /tracks frame; header stamp = that frame's stamp.
std_msgs/Header header
AccelPrediction[] predictions
