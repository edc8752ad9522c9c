"""Every option of every subcommand has a test that drives it through the console script.

``FLAG_TESTS`` maps ``"<subcommand> <option>"`` to the test that exercises it (a flag parsed but not wired makes
that test fail). The parser is walked: an option without an entry here fails, so a new flag needs its test.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

from offboard.cli import build_parser

HERE = Path(__file__).resolve().parent
RUN = "tests/cli/test_run.py::"
CMD = "tests/cli/test_commands.py::"
BAD = "tests/cli/test_bad_input.py::"
HELP = CMD + "test_help_of_each_subcommand_prints_its_usage"
CLOCK = "tests/sim/test_clock.py::"
CHECK = "tests/core/test_check.py::"
TUNE = "tests/core/test_tune.py::"
CAMPAIGN = "tests/campaigns/test_campaign_cli.py::"
AGREEMENT = "tests/campaigns/test_check_agreement.py::"
GCS = CLOCK + "test_sim_cli_opens_the_ground_station_link_from_the_config_or_the_flag_and_no_gcs_disables_it"
MISSION_FLIGHTS = "tests/references/test_mission_flights.py::"
MISSIONS_CLI = "tests/references/test_missions_cli.py::"
CONTROLLERS = "tests/service/test_controllers.py::"
GROUND = "tests/service/test_ground_to_ground.py::"

FLAG_TESTS: dict[str, str] = {
    # offboard run
    "run --help": HELP,
    "run --udp": RUN + "test_run_with_arm_and_end_land_flies_the_config_and_leaves_the_vehicle_landed_and_disarmed",
    "run --udp-out": RUN + "test_run_rate_caps_the_control_rate_and_udp_out_and_signing_key_fly_a_signed_vehicle",
    "run --tcp": RUN + "test_run_over_tcp",
    "run --serial": RUN + "test_run_over_a_serial_port",
    "run --config": RUN + "test_run_with_arm_and_end_land_flies_the_config_and_leaves_the_vehicle_landed_and_disarmed",
    "run --controller-config": RUN + "test_run_torque_faithful_target_system_2_controller_config_and_end_hold",
    "run --vehicle": TUNE + "test_offboard_run_flies_the_tuned_30_g_vehicle_against_offboard_sim_within_2_cm",
    "run --mode": RUN + "test_run_torque_faithful_target_system_2_controller_config_and_end_hold",
    "run --output": RUN + "test_run_torque_faithful_target_system_2_controller_config_and_end_hold",
    "run --rate": RUN + "test_run_rate_caps_the_control_rate_and_udp_out_and_signing_key_fly_a_signed_vehicle",
    "run --arm": RUN + "test_run_with_arm_and_end_land_flies_the_config_and_leaves_the_vehicle_landed_and_disarmed",
    "run --takeover": "tests/service/test_takeover.py::test_takeover_flies_an_airborne_vehicle_without_a_thrust_drop",
    "run --end": RUN + "test_run_with_arm_and_end_land_flies_the_config_and_leaves_the_vehicle_landed_and_disarmed",
    "run --target-system": RUN + "test_run_torque_faithful_target_system_2_controller_config_and_end_hold",
    "run --log-dir": RUN + "test_run_with_arm_and_end_land_flies_the_config_and_leaves_the_vehicle_landed_and_disarmed",
    "run --signing-key": RUN + "test_run_rate_caps_the_control_rate_and_udp_out_and_signing_key_fly_a_signed_vehicle",
    "run --mission": MISSION_FLIGHTS + "test_run_mission_flies_the_missions_reference_against_the_emulator",
    "run --force": CHECK + "test_run_refuses_an_unstable_linearization_unless_force",
    "run --controller": CONTROLLERS + "test_run_controller_px4_position_streams_the_reference_as_position_targets",
    "run --gains": CONTROLLERS + "test_gains_flag_and_loop_keys_choose_the_controller_and_its_gains",
    "run --takeoff": GROUND + "test_run_lands_with_the_law_and_with_px4_from_an_offboard_sim_flight",
    "run --landing": GROUND + "test_run_lands_with_the_law_and_with_px4_from_an_offboard_sim_flight",
    "run --trajectory-start": CONTROLLERS
    + "test_run_controller_se3_integral_flies_the_mission_offboard_with_attitude_targets",
    # offboard demo
    "demo --help": HELP,
    "demo --out": CMD + "test_demo_writes_metrics_logs_and_figures_of_an_attitude_flight",
    "demo --output": CMD + "test_demo_output_torque_flies_the_paper_plant_with_torques_and_no_figures",
    "demo --realtime": CMD + "test_demo_realtime_paces_the_vehicle_by_the_wall_clock",
    "demo --no-figures": CMD + "test_demo_output_torque_flies_the_paper_plant_with_torques_and_no_figures",
    "demo --controller": CONTROLLERS + "test_demo_controller_px4_position_flies_position_targets",
    "demo --mission": MISSION_FLIGHTS + "test_demo_mission_flies_the_square_from_the_ground_on_the_default_vehicle",
    "demo --takeoff": GROUND + "test_demo_takeoff_and_landing_by_px4_fly_auto_takeoff_then_offboard_then_auto_land",
    "demo --landing": GROUND + "test_demo_takeoff_and_landing_by_px4_fly_auto_takeoff_then_offboard_then_auto_land",
    "demo --vehicle": GROUND + "test_demo_flies_an_airframe_with_the_law_offboard_tune_wrote_for_it",
    "demo --controller-config": GROUND + "test_demo_flies_an_airframe_with_the_law_offboard_tune_wrote_for_it",
    # offboard sim
    "sim --help": HELP,
    "sim --vehicle": RUN + "test_run_torque_faithful_target_system_2_controller_config_and_end_hold",
    "sim --udp-out": RUN + "test_run_with_arm_and_end_land_flies_the_config_and_leaves_the_vehicle_landed_and_disarmed",
    "sim --udp-in": RUN + "test_run_rate_caps_the_control_rate_and_udp_out_and_signing_key_fly_a_signed_vehicle",
    "sim --lockstep": CMD + "test_sim_duration_stops_by_itself_and_verbose_logs_at_info",
    "sim --realtime": CMD + "test_sim_realtime_with_speed_paces_by_the_wall_clock",
    "sim --speed": CMD + "test_sim_realtime_with_speed_paces_by_the_wall_clock",
    "sim --duration": CMD + "test_sim_duration_stops_by_itself_and_verbose_logs_at_info",
    "sim --airborne": CMD + "test_sim_airborne_starts_armed_and_hovering_at_the_altitude",
    "sim --tlog": CMD + "test_sim_duration_stops_by_itself_and_verbose_logs_at_info",
    "sim --signing-key": RUN + "test_signing_key_refuses_a_vehicle_signed_with_another_key",
    "sim --controller-latency": CLOCK + "test_sim_cli_controller_latency_is_checked_and_reaches_the_clock",
    "sim --gcs-udp-out": GCS,
    "sim --no-gcs": GCS,
    "sim --verbose": CMD + "test_sim_duration_stops_by_itself_and_verbose_logs_at_info",
    # offboard replicate
    "replicate --help": HELP,
    "replicate --config": CMD + "test_replicate_config_v1_v2_read_the_weights_from_the_files",
    "replicate --mode": CMD + "test_replicate_mode_dt_duration_and_no_figures",
    "replicate --v1": CMD + "test_replicate_config_v1_v2_read_the_weights_from_the_files",
    "replicate --v2": CMD + "test_replicate_config_v1_v2_read_the_weights_from_the_files",
    "replicate --seed": CMD + "test_replicate_seed_changes_the_weights_and_draws_the_figures",
    "replicate --dt": CMD + "test_replicate_mode_dt_duration_and_no_figures",
    "replicate --duration": CMD + "test_replicate_mode_dt_duration_and_no_figures",
    "replicate --out": CMD + "test_replicate_mode_dt_duration_and_no_figures",
    "replicate --no-figures": CMD + "test_replicate_mode_dt_duration_and_no_figures",
    "replicate --mission": MISSIONS_CLI + "test_replicate_mission_flies_the_missions_reference_offline_from_its_start",
    "replicate --force": CHECK + "test_replicate_refuses_an_unstable_linearization_unless_force",
    # offboard check
    "check --help": CHECK + "test_check_help_and_bad_input_are_one_line_errors",
    "check CONFIG": CHECK + "test_check_prints_the_margins_the_poles_of_each_loop_and_an_ok_verdict",
    "check --output": CHECK + "test_check_with_a_slow_inner_loop_exits_1_naming_the_unstable_pole",
    "check --inner-bandwidth": CHECK + "test_check_with_a_slow_inner_loop_exits_1_naming_the_unstable_pole",
    "check --vehicle": TUNE + "test_offboard_tune_writes_a_config_offboard_check_accepts",
    "check --link-delay-ms": CHECK + "test_check_vehicle_reports_the_loop_as_flown_and_fails_it_when_too_late",
    "check --sweep": AGREEMENT + "test_offboard_check_sweep_prints_each_case_and_the_agreement",
    "check --seed": AGREEMENT + "test_offboard_check_sweep_prints_each_case_and_the_agreement",
    "check --workers": AGREEMENT + "test_offboard_check_sweep_prints_each_case_and_the_agreement",
    "check --min-agreement": AGREEMENT + "test_offboard_check_sweep_prints_each_case_and_the_agreement",
    # offboard tune
    "tune --help": TUNE + "test_tune_help_names_the_vehicle_and_its_options",
    "tune VEHICLE": TUNE + "test_offboard_tune_writes_a_config_offboard_check_accepts",
    "tune --output": TUNE + "test_tune_output_torque_and_bandwidth_reach_the_file",
    "tune --bandwidth": TUNE + "test_tune_output_torque_and_bandwidth_reach_the_file",
    "tune --out": TUNE + "test_offboard_tune_writes_a_config_offboard_check_accepts",
    # offboard plot
    "plot --help": HELP,
    "plot LOG_DIR": CMD + "test_plot_of_an_attitude_flight_draws_the_attitude_and_thrust_it_sent_not_torques",
    "plot --out": CMD + "test_plot_redraws_the_figures_into_out",
    # offboard faults
    "faults --help": HELP,
    "faults --quick": CMD + "test_faults_quick_only_out_verbose",
    "faults --only": CMD + "test_faults_quick_only_out_verbose",
    "faults --out": CMD + "test_faults_quick_only_out_verbose",
    "faults --verbose": CMD + "test_faults_quick_only_out_verbose",
    # offboard campaign
    "campaign --help": HELP,
    "campaign CAMPAIGN.YAML": CAMPAIGN + "test_campaign_flies_writes_table_summary_and_figures_and_a_rerun_resumes",
    "campaign --out": CAMPAIGN + "test_campaign_flies_writes_table_summary_and_figures_and_a_rerun_resumes",
    "campaign --jobs": CAMPAIGN + "test_campaign_flies_writes_table_summary_and_figures_and_a_rerun_resumes",
    "campaign --limit": CAMPAIGN + "test_campaign_flies_writes_table_summary_and_figures_and_a_rerun_resumes",
    "campaign --no-figures": CAMPAIGN + "test_campaign_flies_writes_table_summary_and_figures_and_a_rerun_resumes",
    "campaign --quiet": CAMPAIGN + "test_campaign_flies_writes_table_summary_and_figures_and_a_rerun_resumes",
    "campaign --ray": CAMPAIGN + "test_campaign_on_a_local_ray_runtime_gives_the_table_of_local_processes",
    "campaign --ray-address": CAMPAIGN + "test_campaign_joins_a_ray_cluster_at_its_address",
}


def parser_options() -> list[str]:
    """``"<subcommand> <option>"`` for every option (its longest spelling) and positional of every subcommand."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    found = []
    for name, subparser in sub.choices.items():
        for action in subparser._actions:
            if action.option_strings:
                found.append(f"{name} {max(action.option_strings, key=len)}")
            else:
                found.append(f"{name} {(action.metavar or action.dest).upper()}")
    return found


def test_every_option_of_every_subcommand_has_a_test() -> None:
    missing = [opt for opt in parser_options() if opt not in FLAG_TESTS]
    assert not missing, f"options without a test in FLAG_TESTS: {', '.join(missing)}"


def test_the_table_names_tests_that_exist() -> None:
    """The entries with a test name point at real test functions (a renamed test must be renamed here too);
    an entry with a file only (a test another part of the project is adding) is not checked."""
    for option, target in FLAG_TESTS.items():
        path, _, name = target.partition("::")
        if not name:
            continue
        tree = ast.parse((HERE.parents[1] / path).read_text())
        names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert name in names, f"{option}: {target} does not exist"
