/*
 * sbw_bus.h: the sbw-cosim bus contract for C and C++ participants.
 *
 * Mirrors the sample layouts of bus-types/src/lib.rs (BUS_LAYOUT_VERSION 1). A test in
 * bus-types compiles this header with the system C compiler and compares every size and field
 * offset with the Rust definitions, and the contract version and layout hash below with
 * bus-types/src/contract.rs, so the two cannot drift apart silently.
 *
 * How to join a run (services, the ready handshake, which cycle's samples to consume and when
 * to publish, waiting, stamps, what the supervisor does when a participant is late or dies):
 * docs/participants.md. In short, an ECU written against iceoryx2's C/C++ bindings uses the
 * run prefix as iceoryx2's global.prefix, subscribes to "<prefix>/tick", "<prefix>/sensors"
 * and "<prefix>/truth", publishes "<prefix>/actuators" and "<prefix>/timing"; the payload type
 * names are "sbw::Sample<SensorFrame>" and so on (the TYPE_NAME of each payload in
 * bus-types/src/lib.rs); each sample is an sbw_stamp_t followed by the payload. The checksum is
 * CRC-32/AUTOSAR over data id, cycle, sequence, source (little-endian) and the payload bytes
 * (for sbw_tick_t only the bytes up to the end of faults[active_faults - 1]).
 */
#ifndef SBW_BUS_H
#define SBW_BUS_H

#include <stdint.h>

#define SBW_BUS_LAYOUT_VERSION 1u
/* Ready handshake (docs/participants.md): contract version and layout hash (FNV-1a 64 of the
 * canonical layout text, bus_types::contract::layout_text). */
#define SBW_CONTRACT_VERSION 3u
#define SBW_LAYOUT_HASH 0x5e450af5e904465aull
#define SBW_READY_CYCLE 0xffffffffffffffffull
#define SBW_MAX_ACTIVE_FAULTS 8

#define SBW_DATA_ID_TICK 0x5B01u
#define SBW_DATA_ID_DRIVER_COMMAND 0x5B02u
#define SBW_DATA_ID_SENSOR_FRAME 0x5B03u
#define SBW_DATA_ID_ACTUATOR_COMMAND 0x5B04u
#define SBW_DATA_ID_PLANT_TRUTH 0x5B05u
#define SBW_DATA_ID_TIMING_RECORD 0x5B06u

typedef enum { SBW_PARTICIPANT_SUPERVISOR = 0, SBW_PARTICIPANT_DRIVER = 1, SBW_PARTICIPANT_PLANT = 2, SBW_PARTICIPANT_ECU = 3 } sbw_participant_id_t;
typedef enum { SBW_TICK_STEP = 0, SBW_TICK_STOP = 1 } sbw_tick_command_t;
typedef enum { SBW_ECU_MODE_SBW_AFS = 0, SBW_ECU_MODE_SBW = 1, SBW_ECU_MODE_CONVENTIONAL = 2, SBW_ECU_MODE_OPEN_LOOP = 3 } sbw_ecu_mode_t;
typedef enum {
    SBW_ECU_STATE_INIT = 0, SBW_ECU_STATE_NORMAL = 1, SBW_ECU_STATE_DEGRADED_NO_AFS = 2,
    SBW_ECU_STATE_HOLD_AND_RAMP = 3, SBW_ECU_STATE_SAFE_STATE = 4, SBW_ECU_STATE_PASSIVE = 5
} sbw_ecu_state_t;

typedef struct {
    uint64_t cycle;
    uint64_t sequence;
    uint64_t publish_time_ns;
    uint32_t source;
    uint32_t checksum;
} sbw_stamp_t;

typedef struct {
    uint32_t kind;
    uint32_t target;
    uint32_t schedule_index;
    uint32_t channel;
    uint64_t start_cycle;
    double param0;
    double param1;
    uint64_t seed;
} sbw_fault_slot_t;

typedef struct {
    uint64_t cycle;
    double time_s;
    uint64_t period_ns;
    uint64_t release_time_ns;
    uint32_t command;
    uint32_t active_faults;
    sbw_fault_slot_t faults[SBW_MAX_ACTIVE_FAULTS];
} sbw_tick_t;

typedef struct {
    double driver_torque_nm;
    double steer_wheel_angle_target_rad;
    double speed_target_m_s;
} sbw_driver_command_t;

typedef struct {
    double steer_wheel_angle_rad;
    double steer_wheel_rate_rad_s;
    double column_torque_nm;
    double road_wheel_angle_rad;
    double road_wheel_rate_rad_s;
    double yaw_rate_rad_s;
    double lateral_accel_m_s2;
    double speed_m_s;
    double aligning_torque_nm;
    double sw_motor_current_a;
    double fw_motor_current_a;
    uint32_t valid_mask;
    uint32_t actuator_status;
} sbw_sensor_frame_t;

typedef struct {
    double sw_motor_voltage_v;
    double fw_motor_voltage_v;
    double yaw_rate_ref_rad_s;
    double steer_wheel_angle_ref_rad;
    double road_wheel_angle_ref_rad;
    double afs_correction_rad;
    double lateral_velocity_est_m_s;
    uint32_t ecu_state;
    uint32_t ecu_mode;
    uint32_t monitor_flags;
    uint32_t channel_status;
} sbw_actuator_command_t;

typedef struct {
    double time_s;
    double x_m;
    double y_m;
    double psi_rad;
    double vx_m_s;
    double vy_m_s;
    double yaw_rate_rad_s;
    double ay_m_s2;
    double roll_rad;
    double driver_torque_nm;
    double steer_wheel_angle_rad;
    double steer_wheel_rate_rad_s;
    double road_wheel_angle_rad;
    double sw_motor_torque_nm;
    double fw_motor_torque_nm;
    double aligning_torque_nm;
    double sw_motor_voltage_v;
    double fw_motor_voltage_v;
    uint32_t status;
    uint32_t bad_state_index;
} sbw_plant_truth_t;

typedef struct {
    uint64_t cycle;
    uint64_t wake_time_ns;
    uint64_t wake_latency_ns;
    uint64_t exec_ns;
    uint64_t e2e_latency_ns;
    uint64_t input_wait_ns;     /* realtime: scheduled release to input available */
    uint64_t start_latency_ns;  /* realtime: scheduled release to start of the step */
    uint32_t participant;
    uint32_t flags;             /* 1 deadline miss, 2 input missing, 4 timer wake */
} sbw_timing_record_t;

/* Redundant ECU channel -> the other channel, topic <channel>/xlink. */
typedef struct {
    double steer_wheel_angle_rad;
    double steer_wheel_rate_rad_s;
    double column_torque_nm;
    double road_wheel_angle_rad;
    double road_wheel_rate_rad_s;
    double yaw_rate_rad_s;
    double lateral_accel_m_s2;
    double speed_m_s;
    double fw_voltage_computed_v;
    double fw_voltage_applied_v;
    double sw_voltage_computed_v;
    double road_wheel_angle_ref_rad;
    double steer_wheel_angle_ref_rad;
    double reserved_f;
    uint32_t valid_mask;
    uint32_t suspect_mask;
    uint32_t role;
    uint32_t partner_findings;
} sbw_cross_link_t;

/* What travels: a stamp followed by the payload. */
typedef struct { sbw_stamp_t stamp; sbw_tick_t payload; } sbw_tick_sample_t;
typedef struct { sbw_stamp_t stamp; sbw_driver_command_t payload; } sbw_driver_sample_t;
typedef struct { sbw_stamp_t stamp; sbw_sensor_frame_t payload; } sbw_sensor_sample_t;
typedef struct { sbw_stamp_t stamp; sbw_actuator_command_t payload; } sbw_actuator_sample_t;
typedef struct { sbw_stamp_t stamp; sbw_plant_truth_t payload; } sbw_truth_sample_t;
typedef struct { sbw_stamp_t stamp; sbw_timing_record_t payload; } sbw_timing_sample_t;
typedef struct { sbw_stamp_t stamp; sbw_cross_link_t payload; } sbw_cross_link_sample_t;

#endif /* SBW_BUS_H */
