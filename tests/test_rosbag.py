"""ROS bags (ROS 1 and ROS 2, written here with rosbags' writers) -> mission streams, with the
REP 103 frames (FLU body, ENU world) turned into FRD and NED; expected values by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navfusion.errors import MissionError
from navfusion.importers import import_rosbag, write_imported
from navfusion.io.mission import load_mission

rosbags = pytest.importorskip("rosbags", reason="the rosbags package writes the test bags")
from rosbags.typesys import Stores, get_typestore  # noqa: E402

T0 = 1_700_000_000


def _messages(ts, ros1: bool):
    """(topic, msgtype, stamp_ns, message) of a small bag."""
    M = ts.types
    Time = M["builtin_interfaces/msg/Time"]
    Vector3 = M["geometry_msgs/msg/Vector3"]
    Quaternion = M["geometry_msgs/msg/Quaternion"]

    def header(k, frame="base_link"):
        stamp = Time(sec=T0 + k, nanosec=500_000_000)
        Header = M["std_msgs/msg/Header"]
        return (
            Header(seq=k, stamp=stamp, frame_id=frame)
            if ros1
            else Header(stamp=stamp, frame_id=frame)
        )

    s5 = math.sin(math.radians(5.0))
    c5 = math.cos(math.radians(5.0))
    # facing east in ENU (identity), pitched nose up 10 deg: -10 deg about FLU y (left)
    q_pitch = Quaternion(x=0.0, y=-s5, z=0.0, w=c5)
    imu = M["sensor_msgs/msg/Imu"](
        header=header(0),
        orientation=q_pitch,
        orientation_covariance=np.zeros(9),
        angular_velocity=Vector3(x=0.1, y=0.2, z=0.3),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=Vector3(x=0.5, y=0.0, z=9.81),
        linear_acceleration_covariance=np.zeros(9),
    )
    pressure = M["sensor_msgs/msg/FluidPressure"](
        header=header(1), fluid_pressure=101325.0 + 1025.0 * 9.80665 * 10.0, variance=0.0
    )
    Status = M["sensor_msgs/msg/NavSatStatus"]
    cov = np.zeros(9)
    cov[0], cov[4], cov[8] = 4.0, 9.0, 16.0
    fix = M["sensor_msgs/msg/NavSatFix"](
        header=header(2, "gps"),
        status=Status(status=0, service=1),
        latitude=41.5,
        longitude=-70.7,
        altitude=0.0,
        position_covariance=cov,
        position_covariance_type=2,
    )
    no_fix = M["sensor_msgs/msg/NavSatFix"](
        header=header(3, "gps"),
        status=Status(status=-1, service=1),
        latitude=0.0,
        longitude=0.0,
        altitude=0.0,
        position_covariance=cov,
        position_covariance_type=0,
    )
    Twist = M["geometry_msgs/msg/Twist"]
    twist = Twist(linear=Vector3(x=1.5, y=0.2, z=-0.1), angular=Vector3(x=0.0, y=0.0, z=0.0))
    dvl = M["geometry_msgs/msg/TwistWithCovarianceStamped"](
        header=header(4, "dvl"),
        twist=M["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )
    # roll 10 deg (starboard down = FLU +x rotation), facing north (ENU yaw 90)
    q_roll_north = _quat_mul(
        (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)), (s5, 0, 0, c5)
    )
    pose = M["geometry_msgs/msg/Pose"](
        position=M["geometry_msgs/msg/Point"](x=100.0, y=200.0, z=-5.0),
        orientation=Quaternion(
            x=q_roll_north[0], y=q_roll_north[1], z=q_roll_north[2], w=q_roll_north[3]
        ),
    )
    odom = M["nav_msgs/msg/Odometry"](
        header=header(5, "odom"),
        child_frame_id="base_link",
        pose=M["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=M["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
    )
    return [
        ("/imu/data", "sensor_msgs/msg/Imu", imu),
        ("/pressure", "sensor_msgs/msg/FluidPressure", pressure),
        ("/gps/fix", "sensor_msgs/msg/NavSatFix", fix),
        ("/gps/fix", "sensor_msgs/msg/NavSatFix", no_fix),
        ("/dvl/twist", "geometry_msgs/msg/TwistWithCovarianceStamped", dvl),
        ("/odom", "nav_msgs/msg/Odometry", odom),
    ]


def _quat_mul(a, b):
    """Hamilton product a b of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def _write_bag(tmp_path, ros1: bool):
    if ros1:
        from rosbags.rosbag1 import Writer

        ts = get_typestore(Stores.ROS1_NOETIC)
        path = tmp_path / "test.bag"
        writer = Writer(path)
        serialize = ts.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer

        ts = get_typestore(Stores.ROS2_HUMBLE)
        path = tmp_path / "bag2"
        writer = Writer(path, version=9)
        serialize = ts.serialize_cdr
    with writer:
        conns = {}
        for k, (topic, msgtype, msg) in enumerate(_messages(ts, ros1)):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], (T0 + k) * 10**9, serialize(msg, msgtype))
    return path


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_bag_streams_in_frd_and_ned(tmp_path, ros1):
    import pymap3d

    bag = _write_bag(tmp_path, ros1)
    imported = import_rosbag(bag, datum=(41.5, -70.7))
    s = imported.mission.streams
    imu = s["imu"].iloc[0]
    assert imu["t"] == pytest.approx(T0 + 0.5)
    # FLU (0.1, 0.2, 0.3) rad/s -> FRD (0.1, -0.2, -0.3); a level IMU at rest reads -g on z
    np.testing.assert_allclose(imu[["gyro_x", "gyro_y", "gyro_z"]], [0.1, -0.2, -0.3])
    np.testing.assert_allclose(imu[["accel_x", "accel_y", "accel_z"]], [0.5, 0.0, -9.81])
    att = s["attitude"].iloc[0]
    np.testing.assert_allclose(att[["roll", "pitch", "yaw"]], [0.0, 10.0, 90.0], atol=1e-9)
    assert s["depth"]["depth"].iloc[0] == pytest.approx(10.0)
    gnss = s["gnss"]
    assert len(gnss) == 1 and imported.report.refused["gnss"] == {"no_fix": 1}
    assert gnss["sigma_h"].iloc[0] == pytest.approx(math.sqrt(6.5))
    np.testing.assert_allclose(s["dvl"].iloc[0][["vx", "vy", "vz"]], [1.5, -0.2, 0.1])
    nav = s["navlog"].iloc[0]
    lat, lon, _ = pymap3d.enu2geodetic(100.0, 200.0, -5.0, 41.5, -70.7, 0.0)
    assert nav["lat"] == pytest.approx(lat, abs=1e-7)
    assert nav["lon"] == pytest.approx(lon, abs=1e-7)
    assert nav["depth"] == pytest.approx(5.0)
    np.testing.assert_allclose(nav[["roll", "pitch", "yaw"]], [10.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(nav[["u", "v", "w"]], [1.5, -0.2, 0.1])
    mission = load_mission(write_imported(imported, tmp_path / "m"))
    assert set(mission.streams) == {"imu", "attitude", "depth", "gnss", "dvl", "navlog"}


def test_odometry_needs_a_datum_and_topic_map_skips(tmp_path):
    bag = _write_bag(tmp_path, ros1=False)
    with pytest.raises(MissionError, match="--datum LAT,LON"):
        import_rosbag(bag)
    imported = import_rosbag(bag, topic_map={"/odom": "skip"})
    assert "navlog" not in imported.mission.streams
    assert imported.mission.settings.datum.lat == pytest.approx(41.5)  # the first fix


def test_two_topics_for_one_stream_name_both(tmp_path):
    from rosbags.rosbag2 import Writer

    ts = get_typestore(Stores.ROS2_HUMBLE)
    msgs = [m for m in _messages(ts, ros1=False) if m[0] == "/dvl/twist"]
    path = tmp_path / "two"
    with Writer(path, version=9) as writer:
        for topic in ("/dvl/a", "/dvl/b"):
            conn = writer.add_connection(topic, msgs[0][1], typestore=ts)
            writer.write(conn, T0 * 10**9, ts.serialize_cdr(msgs[0][2], msgs[0][1]))
    with pytest.raises(MissionError, match=r"dvl: /dvl/a, /dvl/b"):
        import_rosbag(path, datum=(0.0, 0.0))
    # both missing inputs in one message: the topic choice and the odometry's datum
    both = tmp_path / "both"
    odom = [m for m in _messages(ts, ros1=False) if m[0] == "/odom"][0]
    with Writer(both, version=9) as writer:
        for topic, (_, msgtype, msg) in (("/dvl/a", msgs[0]), ("/dvl/b", msgs[0]), ("/odom", odom)):
            conn = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conn, T0 * 10**9, ts.serialize_cdr(msg, msgtype))
    with pytest.raises(MissionError, match=r"dvl: /dvl/a, /dvl/b.*--datum LAT,LON"):
        import_rosbag(both)
    picked = import_rosbag(path, datum=(0.0, 0.0), topic_map={"/dvl/b": "skip"})
    assert len(picked.mission.streams["dvl"]) == 1
