"""Files written the way the real highD dataset writes them (2 decimals, CRLF, highD values)."""

from __future__ import annotations

from pathlib import Path

import pytest

from reach_risk_ros.offline.highd.reader import read_recording
from reach_risk_ros.offline.highd.road_frame import road_frame_tracks, road_lane_markings

RECORDING_META = (
    "id,frameRate,locationId,speedLimit,month,weekDay,startTime,duration,totalDrivenDistance,"
    "totalDrivenTime,numVehicles,numCars,numTrucks,upperLaneMarkings,lowerLaneMarkings\r\n"
    "3,25,2,-1.00,09.2017,Tue,08:38,0.08,2.92,0.16,2,1,1,8.51;12.59;16.43,21.00;24.96;28.80\r\n"
)
TRACKS_META = (
    "id,width,height,initialFrame,finalFrame,numFrames,class,drivingDirection,traveledDistance,"
    "minXVelocity,maxXVelocity,meanXVelocity,minDHW,minTHW,minTTC,numLaneChanges\r\n"
    "1,4.85,2.12,1,2,2,Car,2,1.63,40.85,40.87,40.86,-1.00,-1.00,-1.00,0\r\n"
    "2,11.82,2.50,1,2,2,Truck,1,1.29,23.91,23.93,23.92,35.10,1.47,-1.00,0\r\n"
)
TRACKS_HEADER = (
    "frame,id,x,y,width,height,xVelocity,yVelocity,xAcceleration,yAcceleration,"
    "frontSightDistance,backSightDistance,dhw,thw,ttc,precedingXVelocity,precedingId,"
    "followingId,leftPrecedingId,leftAlongsideId,leftFollowingId,rightPrecedingId,"
    "rightAlongsideId,rightFollowingId,laneId\r\n"
)
TRACKS = TRACKS_HEADER + (
    "1,1,362.26,21.68,4.85,2.12,40.85,0.00,0.30,0.00,50.89,362.26,0.00,0.00,0.00,0.00,"
    "0,0,0,0,0,0,0,0,5\r\n"
    "2,1,363.89,21.68,4.85,2.12,40.87,-0.01,0.30,0.01,49.26,363.89,0.00,0.00,0.00,0.00,"
    "0,0,0,0,0,0,0,0,5\r\n"
    "1,2,150.40,13.10,11.82,2.50,-23.91,0.12,-0.05,0.02,150.40,249.78,35.10,1.47,-1.00,"
    "-24.50,0,0,0,0,0,0,0,0,3\r\n"
    "2,2,149.44,13.11,11.82,2.50,-23.93,0.12,-0.05,0.02,149.44,250.74,35.11,1.47,-1.00,"
    "-24.50,0,0,0,0,0,0,0,0,3\r\n"
)


def test_reads_highd_formatting(tmp_path: Path) -> None:
    (tmp_path / "03_recordingMeta.csv").write_bytes(RECORDING_META.encode())
    (tmp_path / "03_tracksMeta.csv").write_bytes(TRACKS_META.encode())
    (tmp_path / "03_tracks.csv").write_bytes(TRACKS.encode())
    rec = read_recording(tmp_path, 3)
    assert rec.frame_rate_hz == 25.0
    assert rec.speed_limit_mps == -1.0
    assert rec.recording_meta["month"] == "09.2017"  # kept as text, not parsed as a number
    assert rec.upper_lane_markings == (8.51, 12.59, 16.43)
    tracks = road_frame_tracks(rec)
    car, truck = tracks[1], tracks[2]
    assert car.x[0] == pytest.approx(362.26 + 4.85 / 2)
    assert car.y[0] == pytest.approx(-(21.68 + 2.12 / 2))
    assert car.vy[1] == pytest.approx(0.01)
    assert truck.x[0] == pytest.approx(-(150.40 + 11.82 / 2))
    assert truck.y[0] == pytest.approx(13.10 + 2.50 / 2)
    assert truck.vx[0] == pytest.approx(23.91)
    assert truck.ax[0] == pytest.approx(0.05)
    assert (truck.vehicle_class, truck.length, truck.width) == ("Truck", 11.82, 2.5)
    assert road_lane_markings(rec, 2) == pytest.approx((-28.80, -24.96, -21.00))
